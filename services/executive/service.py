"""The executive: clicks -> behaviours (003 Fig. 2), the robot's state, the safety monitors.

- **Robot state** from sensing: manipulation's `GripperStatus` (holding -> Object_In_Gripper,
  empty -> Free_To_Grasp; stale or missing -> unknown, and clicks are refused with that reason).
- **Clicks**: accepted clicks from the interface (``interface/click``). When the robot waits for a
  click (ready, no fault), a click starts a `ClickRun` (behaviours.py): the selection cascade
  (selection.py) gathers context, then the behaviour runs. The executive answers each click on
  ``executive/click/status`` (taken, or refused with the reason).
- **The rule for a click while busy**: it is refused with a reason ("I am busy ..."), except the
  answer to the robot's own request for a second click. ``executive/stop`` (`elle stop`) cancels
  the running behaviour: every child goal is cancelled (the actions' owners stop their actuators).
- **Safety monitors** (monitors.py), at ``monitors.check_hz`` whatever runs: a needed service's
  liveliness token gone or its heartbeat stale, or the estop latched -> the running behaviour is
  cancelled (its goals cancelled: navigation zeroes its drive, manipulation stops the arm), the
  executive's stop on the base gate (``navigation/stop/executive``) is engaged, the behaviour
  fails with the reason, and the executive waits (mode ``fault`` / ``estop``) until the fault is
  gone; then it clears its stop and is ready again, without a restart of the stack. If the
  actuator's owner itself is gone, the hardware's rules stop it: the lease ends with the owner's
  liveliness token and the base's command watchdog zeroes it within 0.25 s (sim README).
- **State**: `ExecutiveState` on ``executive/state`` at ``state_hz`` and on every change;
  `BehaviourOutcome` on ``executive/outcome`` when a behaviour ends; a timeline (JSON) per
  behaviour in the run folder.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any

from schemas.click import Click, ClickRequest, ClickStatus
from schemas.common import Heartbeat
from schemas.executive import BehaviourOutcome, ExecutiveState, StopRequest
from schemas.hw import EStopState, Odometry
from schemas.interface import ListenCmd
from schemas.manipulation import ArmMonitorEvent, GripperStatus
from schemas.navigation import BaseGateStatus, BaseStop
from schemas.specs import ALL_ACTIONS

from services.common.actions import ActionClient
from services.common.bus import Fifo, Latest, StaleInput
from services.common.robot import RobotDescription
from services.common.service import Service
from services.executive.behaviours import BehaviourFailed, ClickRun
from services.executive.config import ExecutiveConfig
from services.executive.io import IO, USED
from services.executive.selection import Context, validate
from services.executive.monitors import Fault, ServiceSeen, check_estop, check_services

GATE_MONITOR = "executive"
"""The name of the executive's stop on navigation's base gate."""


class ExecutiveService(Service):
    name = "executive"
    IO = IO
    Config = ExecutiveConfig

    async def setup(self) -> None:
        cfg: ExecutiveConfig = self.config
        k, bus = self.keys, self.bus
        self.robot = RobotDescription.default()
        rd = self.robot
        arm_base_top = float(rd.arm_base_in_base(rd.zenither.max_height_m)[2, 3])
        self.selection = cfg.selection.pure(max_height_m=arm_base_top + rd.arm.base_height_m + rd.arm.upper_arm_m)
        # outputs
        self.pub_state = bus.publisher(k.service("executive", "state"), ExecutiveState)
        self.pub_outcome = bus.publisher(k.service("executive", "outcome"), BehaviourOutcome)
        self.pub_click_status = bus.publisher(k.service("executive", "click", "status"), ClickStatus)
        self.pub_request = bus.publisher(k.click_request, ClickRequest)
        self.pub_stop = bus.publisher(k.base_gate_stop(GATE_MONITOR), BaseStop, lane="safety")
        self.pub_listen = bus.publisher(k.interface_listen, ListenCmd)
        self._listening: bool | None = None
        # inputs
        mon = cfg.monitors
        self._gripper = bus.subscribe(k.service("manipulation", "gripper"), GripperStatus, Latest(),
                                      max_age_s=mon.gripper_max_age_s, callback=self._on_gripper)
        self._odom = bus.subscribe(k.base_odom, Odometry, Latest(), max_age_s=mon.odom_max_age_s)
        self._estop = bus.subscribe(k.estop_state, EStopState, Latest())
        self._gate = bus.subscribe(k.base_gate_status, BaseGateStatus, Latest())
        bus.subscribe(k.click, Click, Fifo(16), self._on_click)
        bus.subscribe(k.click_status, ClickStatus, Fifo(32), self._on_interface_status)
        bus.subscribe(k.service("executive", "stop"), StopRequest, Fifo(8), self._on_stop)
        bus.subscribe(k.service("manipulation", "monitor"), ArmMonitorEvent, Fifo(16), self._on_arm_event)
        self._beats = bus.subscribe(k.heartbeat("*"), Heartbeat, Fifo(256), self._on_heartbeat)
        self.seen: dict[str, ServiceSeen] = {}
        bus.watch_liveliness(k.live("*"), self._on_live)
        self._clients: dict[str, ActionClient] = {spec.title: ActionClient(bus, spec, clock=self.clock)
                                                  for spec in ALL_ACTIONS if spec.title in USED}
        self.children: set[Any] = set()
        # state
        self.st = ExecutiveState(header=self.header(), mode="starting")
        self._published: ExecutiveState | None = None
        self.faults: list[Fault] = []
        self.run_task: asyncio.Task | None = None
        self.cancel_reason = ""
        self.cancel_by_fault = False
        self._pending: tuple[str, asyncio.Future] | None = None
        self._stop_engaged: bool | None = None
        self.events: list[str] = []
        self.spawn(self._monitor_loop(), name="monitors")
        self.spawn(self._state_loop(), name="state")

    async def teardown(self) -> None:
        if self.run_task is not None and not self.run_task.done():
            self.cancel_reason = "the executive is stopping"
            self.run_task.cancel()
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(asyncio.shield(self.run_task), 3.0)
        for c in self._clients.values():
            with contextlib.suppress(Exception):
                await c.close()

    # -- helpers the behaviours use -------------------------------------------------------------
    def client(self, spec: Any) -> ActionClient:
        return self._clients[spec.title]

    def adopt(self, handle: Any) -> None:
        """A child goal of the running behaviour stays the executive's until it has *ended*, not
        only until the behaviour has: a cancelled goal whose clean-up outlasts the behaviour's
        bound (its own child's cancel cannot reach a hung service) keeps the executive
        ``stopping`` and refusing clicks, so that the next click never finds that service still
        busy with the old goal (seen with a SIGSTOPped perception under navigation's Coarse)."""
        self.children.add(handle)

        def ended(h: Any) -> None:
            self.children.discard(h)
            self._check()

        handle.add_done_callback(ended)

    def ending(self) -> list[str]:
        """The child goals of a finished behaviour that have not ended yet (action titles)."""
        return sorted({h.client.spec.title for h in self.children if not h.done()})

    def odom_pose(self) -> Any:
        try:
            return self._odom.fresh().pose
        except StaleInput as exc:
            raise BehaviourFailed("I lost track of where I am (my wheel odometry stopped)", exc.reason) from None

    def set_step(self, step: str, progress: float, text: str = "") -> None:
        self._update(step=step, progress=max(self.st.progress, min(1.0, progress)), text=text or step)

    def set_behaviour(self, name: str) -> None:
        self._update(behaviour=name, text=f"running {name}")

    async def request_click(self, req: ClickRequest) -> Click:
        """Ask the user for a click (the interface watches for the laser) and wait for it."""
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._pending = (req.id, fut)
        self._update(waiting_for_click=True, text=req.reason)
        self.pub_request.put(ClickRequest(header=self.header(), id=req.id, reason=req.reason,
                                          previous_click_id=req.previous_click_id, timeout_s=req.timeout_s))
        try:
            return await self.clock.wait_for(asyncio.shield(fut), req.timeout_s, "the second click")
        except asyncio.TimeoutError:
            raise BehaviourFailed(f"I did not see a second click within {req.timeout_s:.0f} s; please point again") from None
        finally:
            self._pending = None
            self._update(waiting_for_click=False)

    # -- robot state ------------------------------------------------------------------------------
    def robot_state(self) -> str:
        try:
            g = self._gripper.fresh()
        except StaleInput:
            return "unknown"
        return {"holding": "Object_In_Gripper", "empty": "Free_To_Grasp"}.get(g.state, "unknown")

    def arm_out(self) -> bool:
        """Manipulation says the arm is not in its driving pose (an action stopped part-way: the
        estop, a restart, a failed grasp); unknown counts as not out (older manipulation)."""
        try:
            return self._gripper.fresh().arm_stowed is False
        except StaleInput:
            return False

    async def confirm_robot_state(self, want: str, timeout_s: float = 2.0) -> bool:
        """Wait (robot time) until the gripper status says ``want``: a behaviour's post-condition
        comes from sensing, not from the action's word."""
        t_end = self.now() + timeout_s
        while self.robot_state() != want and self.now() < t_end:
            await self.clock.sleep(0.05)
        return self.robot_state() == want

    def _on_gripper(self, _msg: GripperStatus) -> None:
        rs = self.robot_state()
        if rs != self.st.robot_state:
            self._update(robot_state=rs)

    # -- inputs -----------------------------------------------------------------------------------
    def _on_live(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        s = self.seen.setdefault(name, ServiceSeen())
        s.alive = alive
        if alive:
            s.heartbeat_wall_s = None  # a new process: wait for its first heartbeat
            if name == "navigation":
                self._stop_engaged = None  # a restarted gate has no latch: send ours again
            if name == "interface":
                self._listening = None  # a restarted interface: tell it again whether to watch
        self._check()

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        s = self.seen.setdefault(hb.service, ServiceSeen())
        s.heartbeat_wall_s, s.state = time.monotonic(), hb.state

    def _on_arm_event(self, ev: ArmMonitorEvent) -> None:
        self.events.append(f"{self.now():.2f} s: arm stopped by the collision monitor: {ev.kind} {ev.value:.2f} > "
                           f"{ev.threshold:.2f} ({ev.reason})")

    def _on_stop(self, req: StopRequest) -> None:
        if self.run_task is not None and not self.run_task.done():
            self.log.info("stop requested: %s", req.reason)
            self._cancel_run(f"stopped: {req.reason}")

    def _refuse(self, click: Click, reason: str) -> None:
        self.log.info("click %s refused: %s", click.id, reason)
        self.pub_click_status.put(ClickStatus(header=self.header(), id=click.id, accepted=False, reason=reason))
        self._update(last_outcome="refused", last_reason=reason, click_id=click.id)

    def _on_interface_status(self, st: ClickStatus) -> None:
        """The interface ends a click request without a click (timed out, lost in a restart,
        superseded): the wait for the second click fails with its reason."""
        if self._pending is not None and st.id == self._pending[0] and not st.accepted and not self._pending[1].done():
            self._pending[1].set_exception(BehaviourFailed(f"I did not get your second click ({st.reason})"))

    def _on_click(self, click: Click) -> None:
        if self._pending is not None and click.request_id == self._pending[0]:
            if not self._pending[1].done():
                self._pending[1].set_result(click)
            self.pub_click_status.put(ClickStatus(header=self.header(), id=click.id, accepted=True,
                                                  reason="the second click"))
            return
        if self.run_task is not None and not self.run_task.done():
            self._refuse(click, f"I am busy ({self.st.behaviour or 'deciding'}: {self.st.step}); "
                                "stop me first (elle stop) and click again")
            return
        if self.faults:
            self._refuse(click, "I cannot act now: " + "; ".join(f.reason for f in self.faults))
            return
        if self.ending():
            self._refuse(click, f"I am still stopping what I was doing ({', '.join(self.ending())}); click again in a moment")
            return
        if click.header.frame not in ("base", ""):
            self._refuse(click, f"I act on clicks in the base frame, not {click.header.frame!r}")
            return
        self.run_task = asyncio.ensure_future(self._run_click(click))

    # -- one click ---------------------------------------------------------------------------------
    def _cancel_run(self, reason: str, *, fault: bool = False) -> None:
        self.cancel_reason = reason
        self.cancel_by_fault = fault
        if self.run_task is not None and not self.run_task.done():
            self._update(mode="stopping", text=reason)
            self.run_task.cancel()

    async def _run_click(self, click: Click) -> None:
        rs = self.robot_state()
        try:
            run = ClickRun(self, click, rs)
        except BehaviourFailed as exc:
            self._refuse(click, exc.reason)
            return
        bad = validate(Context(robot_state=rs, click_base_m=tuple(click.point_m)), self.selection)
        if bad is not None:
            self._refuse(click, bad)
            return
        self.cancel_reason, self.cancel_by_fault = "", False
        self.events = []
        self.pub_click_status.put(ClickStatus(header=self.header(), id=click.id, accepted=True, reason="taken"))
        self._update(mode="busy", behaviour="", step="deciding", progress=0.0, click_id=click.id,
                     text="deciding what to do", last_outcome="", last_reason="")
        outcome, reason = "succeeded", ""
        try:
            name = await run.choose()
            self.log.info("click %s -> %s", click.id, name)
            await run.run_behaviour(name)
            reason = f"{name} done"
        except BehaviourFailed as exc:
            outcome, reason = exc.outcome, exc.reason
            self.log.warning("click %s: %s: %s (%s)", click.id, outcome, exc.reason, exc.detail)
        except asyncio.CancelledError:
            outcome, reason = ("failed" if self.cancel_by_fault else "cancelled"), (self.cancel_reason or "cancelled")
        except Exception as exc:  # noqa: BLE001 - never let a behaviour kill the executive
            self.errors += 1
            self.log.exception("click %s: software fault", click.id)
            outcome, reason = "failed", f"something went wrong in my software ({type(exc).__name__})"
        finally:
            self._finish(run, outcome, reason)

    def _finish(self, run: ClickRun, outcome: str, reason: str) -> None:
        now = self.now()
        for rec in run.steps:
            if rec.ended_s is None:
                rec.ended_s, rec.outcome = now, outcome
        out = BehaviourOutcome(header=self.header(), click_id=run.first_click.id,
                               second_click_id=run.click.id if run.click.id != run.first_click.id else "",
                               behaviour=run.behaviour or "",
                               outcome=outcome, reason=reason, click_m=tuple(float(v) for v in run.click.point_m),
                               steps=run.steps, robot_state_after=self.robot_state(), duration_s=now - run.t0)
        self.pub_outcome.put(out)
        self._write_timeline(out)
        mode = self._idle_mode()
        self._update(mode=mode, step="", progress=1.0 if outcome == "succeeded" else self.st.progress,
                     last_outcome=outcome, last_reason=reason, behaviours_run=self.st.behaviours_run + 1,
                     text={"waiting": "ready for a click", "stopping": f"waiting for {', '.join(self.ending())} to end"}.get(
                         mode, self.st.text), waiting_for_click=False)

    def _timeline_dir(self) -> Path:
        if self.config.timeline_dir:
            return Path(self.config.timeline_dir)
        run_dir = os.environ.get("ELLE_RUN_DIR")
        return Path(run_dir) / "timelines" if run_dir else Path("runs") / "executive" / "timelines"

    def _write_timeline(self, out: BehaviourOutcome) -> None:
        try:
            d = self._timeline_dir()
            d.mkdir(parents=True, exist_ok=True)
            doc = json.loads(out.model_dump_json())
            doc["events"] = list(self.events)
            name = f"{time.strftime('%Y%m%d-%H%M%S')}-{out.click_id}-{out.behaviour or 'none'}.json"
            (d / name).write_text(json.dumps(doc, indent=1))
        except OSError as exc:
            self.log.warning("could not write the timeline: %s", exc)

    # -- monitors and state ------------------------------------------------------------------------
    def _check(self) -> None:
        mon = self.config.monitors
        est = self._estop.latest
        faults = check_services(self.seen, mon.services, time.monotonic(), mon.heartbeat_timeout_s)
        faults += check_estop(est.engaged if est is not None else None, getattr(est, "reason", "") if est else "")
        if [f.reason for f in faults] != [f.reason for f in self.faults]:
            for f in faults:
                if f not in self.faults:
                    self.log.warning("monitor: %s", f.reason)
        self.faults = faults
        busy = self.run_task is not None and not self.run_task.done()
        if faults and busy and self.st.mode != "stopping":
            self._cancel_run("; ".join(f.reason for f in faults), fault=True)
        engage = bool(faults)
        if engage != self._stop_engaged and self.seen.get("navigation", ServiceSeen()).alive:
            self.pub_stop.put(BaseStop(header=self.header(), engaged=engage,
                                       reason="; ".join(f.reason for f in faults)[:500] if engage else ""))
            self._stop_engaged = engage
        if not busy:
            mode = self._idle_mode()
            if faults:
                self._update(mode=mode, text="; ".join(f.reason for f in faults))
            elif mode == "stopping":
                self._update(mode=mode, text=f"waiting for {', '.join(self.ending())} to end")
            elif self.st.mode in ("starting", "fault", "estop", "stopping"):
                self._update(mode="waiting", text="ready for a click")
        self._update(faults=[f.reason for f in faults], robot_state=self.robot_state())

    def _idle_mode(self) -> str:
        """The mode with no behaviour running: a fault or the estop; ``stopping`` while a goal of
        the last behaviour is still ending; else ``waiting`` (ready for a click)."""
        if self.faults:
            return "estop" if any(f.kind == "estop" for f in self.faults) else "fault"
        return "stopping" if self.ending() else "waiting"

    async def _monitor_loop(self) -> None:
        period = 1.0 / self.config.monitors.check_hz
        while True:
            self._check()
            await asyncio.sleep(period)  # the monitors' own rate is wall time (see config)

    def _listen(self) -> None:
        """Waiting for a click: the interface watches for the laser spot; busy (or faulted): it
        does not (a second click is asked for with a `ClickRequest`)."""
        want = self.config.listen_when_waiting and self.st.mode == "waiting"
        if want != self._listening and self.seen.get("interface", ServiceSeen()).alive:
            self.pub_listen.put(ListenCmd(header=self.header(), on=want,
                                          reason="ready for a click" if want else f"executive {self.st.mode}"))
            self._listening = want

    def _update(self, **kw: Any) -> None:
        self.st = self.st.model_copy(update=kw)
        self._listen()
        if self._published is None or self._differs(self._published, self.st):
            self._publish()

    @staticmethod
    def _differs(a: ExecutiveState, b: ExecutiveState) -> bool:
        skip = {"header"}
        return a.model_dump(exclude=skip) != b.model_dump(exclude=skip)

    def _publish(self) -> None:
        self.st = self.st.model_copy(update={"header": self.header()})
        self.pub_state.put(self.st)
        self._published = self.st

    async def _state_loop(self) -> None:
        while True:
            self._publish()
            await self.clock.sleep(1.0 / self.config.state_hz)
