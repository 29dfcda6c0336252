"""Actions over the Bus: goal -> feedback* -> result, with cancel, a timeout and an id.

The key layout and envelopes are in `schemas.action`. A server:

    async def scan(goal: ScanGoal, ctx: GoalContext[ScanFeedback]) -> ScanResult:
        ctx.feedback(ScanFeedback(fraction=0.5))
        ...
    server = ActionServer(bus, "perception", "scan", ScanGoal, ScanFeedback, ScanResult, scan)

A client:

    client = ActionClient(bus, "perception", "scan", ScanGoal, ScanFeedback, ScanResult)
    handle = await client.send(ScanGoal(...), timeout_s=30)
    result = await handle.result()      # schemas.action.Result[ScanResult]

The client fails the goal at once when the server's liveliness token ``<ns>/live/<service>``
vanishes, and cancels and fails it (``timed_out``) when the timeout expires.
"""

from __future__ import annotations

import asyncio
import logging
import uuid
from typing import Any, Awaitable, Callable, Generic, TypeVar

from pydantic import BaseModel

from schemas.action import (
    TERMINAL_STATES,
    ActionStatus,
    CancelRequest,
    Feedback,
    GoalRequest,
    GoalResponse,
    GoalState,
    Result,
)
from schemas.common import Header

from services.common.bus import Bus, Fifo, QueryError, RequestError

log = logging.getLogger("elle.actions")
G = TypeVar("G", bound=BaseModel)
F = TypeVar("F", bound=BaseModel)
R = TypeVar("R", bound=BaseModel)


def _envelopes(goal_type: type, feedback_type: type, result_type: type) -> tuple[type, type, type]:
    """The three parametrised envelopes of one action (server and client build the same)."""
    return GoalRequest[goal_type], Feedback[feedback_type], Result[result_type]  # type: ignore[valid-type]


class ActionFailed(Exception):
    """Raise in an action handler to fail the goal with a reason a person can read; ``result``
    may carry partial data."""

    def __init__(self, reason: str, result: Any = None):
        super().__init__(reason)
        self.reason = reason
        self.result = result


class GoalContext(Generic[F]):
    """What a running goal's handler gets besides the goal: its id, feedback, cancel state."""

    def __init__(self, server: "ActionServer", goal_id: str):
        self._server = server
        self.goal_id = goal_id

    def feedback(self, fb: F) -> None:
        self._server._feedback(self.goal_id, fb)


class ActionServer(Generic[G, F, R]):
    """Serves one action. ``concurrent=False`` (default) rejects a goal while another runs —
    robot hardware does one thing at a time — unless ``preempt=True``, which cancels the old."""

    def __init__(
        self,
        bus: Bus,
        service: str,
        name: str,
        goal_type: type[G],
        feedback_type: type[F],
        result_type: type[R],
        handler: Callable[[G, GoalContext[F]], Awaitable[R]],
        *,
        concurrent: bool = False,
        preempt: bool = False,
        now: Callable[[], float] | None = None,
    ):
        self.bus, self.service, self.name = bus, service, name
        self.handler = handler
        self.concurrent, self.preempt = concurrent, preempt
        self._now = now or (lambda: 0.0)
        self.GoalReq, self.FeedbackMsg, self.ResultMsg = _envelopes(goal_type, feedback_type, result_type)
        self.running: dict[str, asyncio.Task] = {}
        k = bus.keys
        self._status_pub = bus.publisher(k.action(service, name, "status"), ActionStatus)
        bus.serve(k.action(service, name, "goal"), self.GoalReq, GoalResponse, self._on_goal)
        bus.serve(k.action(service, name, "cancel"), CancelRequest, GoalResponse, self._on_cancel)

    def _header(self) -> Header:
        return Header(stamp_s=self._now())

    def _status(self, goal_id: str, state: GoalState, reason: str = "") -> None:
        self._status_pub.put(ActionStatus(header=self._header(), action=self.name, goal_id=goal_id, state=state, reason=reason))

    def _feedback(self, goal_id: str, fb: Any) -> None:
        key = self.bus.keys.action(self.service, self.name, "feedback", goal_id)
        self.bus.publish(key, self.FeedbackMsg(header=self._header(), goal_id=goal_id, feedback=fb))

    def _result(self, goal_id: str, state: GoalState, reason: str = "", result: Any = None) -> None:
        key = self.bus.keys.action(self.service, self.name, "result", goal_id)
        self.bus.publish(key, self.ResultMsg(header=self._header(), goal_id=goal_id, state=state, reason=reason, result=result))
        self._status(goal_id, state, reason)

    async def _on_goal(self, req: Any) -> GoalResponse:
        if self.running and not self.concurrent:
            if not self.preempt:
                busy = ", ".join(self.running)
                self._status(req.goal_id, "rejected", f"busy with goal {busy}")
                return GoalResponse(goal_id=req.goal_id, accepted=False, reason=f"{self.name} is busy with goal {busy}")
            for gid, task in list(self.running.items()):
                task.cancel()
        if req.goal_id in self.running:
            raise RequestError(f"goal id {req.goal_id} is already running")
        task = asyncio.ensure_future(self._execute(req))
        self.running[req.goal_id] = task
        task.add_done_callback(lambda _t, gid=req.goal_id: self.running.pop(gid, None))
        self._status(req.goal_id, "accepted")
        return GoalResponse(goal_id=req.goal_id, accepted=True)

    async def _execute(self, req: Any) -> None:
        gid = req.goal_id
        self._status(gid, "executing")
        try:
            result = await asyncio.wait_for(self.handler(req.goal, GoalContext(self, gid)), req.timeout_s)
        except asyncio.TimeoutError:
            self._result(gid, "timed_out", f"goal did not finish within {req.timeout_s:.1f} s")
        except asyncio.CancelledError:
            self._result(gid, "canceled", "canceled")
        except ActionFailed as exc:
            self._result(gid, "failed", exc.reason, exc.result)
        except Exception as exc:
            log.exception("action %s goal %s crashed", self.name, gid)
            self._result(gid, "failed", f"internal error: {exc!r}")
        else:
            self._result(gid, "succeeded", "", result)

    async def _on_cancel(self, req: CancelRequest) -> GoalResponse:
        task = self.running.get(req.goal_id)
        if task is None:
            return GoalResponse(goal_id=req.goal_id, accepted=False, reason="no such running goal")
        task.cancel()
        return GoalResponse(goal_id=req.goal_id, accepted=True)

    async def cancel_all(self) -> None:
        tasks = list(self.running.values())
        for t in tasks:
            t.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)


class GoalHandle(Generic[F, R]):
    """A sent goal: ``await result()``, ``feedback`` queue, ``await cancel()``."""

    def __init__(self, client: "ActionClient", goal_id: str):
        self.client = client
        self.goal_id = goal_id
        self.feedback: asyncio.Queue = asyncio.Queue(maxsize=256)
        self._done: asyncio.Future = asyncio.get_running_loop().create_future()
        self._subs: list[Any] = []

    def _finish(self, res: Any) -> None:
        if not self._done.done():
            self._done.set_result(res)
        for s in self._subs:
            s.close()
        self._subs.clear()
        self.client._handles.pop(self.goal_id, None)

    def done(self) -> bool:
        return self._done.done()

    async def result(self) -> Any:
        """The `Result` envelope (``state`` says how it ended)."""
        return await asyncio.shield(self._done)

    async def cancel(self, timeout: float = 2.0) -> None:
        try:
            await self.client.bus.query(
                self.client.bus.keys.action(self.client.service, self.client.name, "cancel"),
                CancelRequest(goal_id=self.goal_id),
                GoalResponse,
                timeout=timeout,
            )
        except QueryError as exc:
            log.warning("cancel of %s: %s", self.goal_id, exc)


class ActionClient(Generic[G, F, R]):
    def __init__(
        self,
        bus: Bus,
        service: str,
        name: str,
        goal_type: type[G],
        feedback_type: type[F],
        result_type: type[R],
    ):
        self.bus, self.service, self.name = bus, service, name
        self.GoalReq, self.FeedbackMsg, self.ResultMsg = _envelopes(goal_type, feedback_type, result_type)
        self._handles: dict[str, GoalHandle] = {}
        self.server_alive = False
        bus.watch_liveliness(bus.keys.live(service), self._on_liveliness)

    def _on_liveliness(self, key: str, alive: bool) -> None:
        self.server_alive = alive
        if not alive:
            for handle in list(self._handles.values()):
                handle._finish(self.ResultMsg(goal_id=handle.goal_id, state="failed", reason=f"server {self.service} died (liveliness token gone)"))

    async def send(self, goal: G, timeout_s: float = 60.0, *, accept_timeout_s: float = 5.0) -> GoalHandle:
        """Send a goal; returns its handle once accepted. A rejected goal's handle is already done
        with state ``rejected`` and the server's reason."""
        gid = uuid.uuid4().hex[:12]
        handle: GoalHandle = GoalHandle(self, gid)
        k = self.bus.keys

        def on_feedback(msg: Any) -> None:
            if handle.feedback.full():
                handle.feedback.get_nowait()
            handle.feedback.put_nowait(msg.feedback)

        handle._subs.append(self.bus.subscribe(k.action(self.service, self.name, "feedback", gid), self.FeedbackMsg, Fifo(256), on_feedback))
        handle._subs.append(self.bus.subscribe(k.action(self.service, self.name, "result", gid), self.ResultMsg, Fifo(4), handle._finish))
        self._handles[gid] = handle
        try:
            resp = await self.bus.query(
                k.action(self.service, self.name, "goal"),
                self.GoalReq(goal_id=gid, timeout_s=timeout_s, goal=goal),
                GoalResponse,
                timeout=accept_timeout_s,
            )
        except QueryError as exc:
            handle._finish(self.ResultMsg(goal_id=gid, state="rejected", reason=exc.reason))
            return handle
        if not resp.accepted:
            handle._finish(self.ResultMsg(goal_id=gid, state="rejected", reason=resp.reason))
            return handle
        asyncio.ensure_future(self._watch_timeout(handle, timeout_s))
        return handle

    async def _watch_timeout(self, handle: GoalHandle, timeout_s: float) -> None:
        # the server enforces the timeout itself; this is the backstop for a hung server
        try:
            await asyncio.wait_for(asyncio.shield(handle._done), timeout_s + 2.0)
        except asyncio.TimeoutError:
            await handle.cancel()
            handle._finish(self.ResultMsg(goal_id=handle.goal_id, state="timed_out", reason=f"no result within {timeout_s:.1f} s"))

    async def run(self, goal: G, timeout_s: float = 60.0) -> Any:
        """Send and wait for the `Result` envelope."""
        handle = await self.send(goal, timeout_s)
        return await handle.result()


def is_terminal(state: str) -> bool:
    return state in TERMINAL_STATES
