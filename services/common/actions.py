"""Actions over the Bus: goal -> feedback* -> result, with cancel, a robot-time timeout and an id.

The key layout and envelopes are in `schemas.action`; every action is declared once as an
`schemas.specs.ActionSpec`. A server:

    async def scan(goal: ScanGoal, ctx: GoalContext[ScanFeedback]) -> ScanResult:
        ctx.feedback(ScanFeedback(...))
        child = await ctx.run(drive_client, DriveGoal(...), timeout_s=20)   # a child goal
        ...
    server = ActionServer(bus, PERCEPTION_SCAN, scan, clock=clock)

A client:

    client = ActionClient(bus, PERCEPTION_SCAN, clock=clock)
    async with client.goal(ScanGoal(...), timeout_s=30) as handle:   # cancelled on the way out
        result = await handle.result()                               # schemas.action.Result
    await client.close()

Structure (the rules the tests check):

- **Cancelling a goal cancels what it started.** A handler's child goals (`GoalContext.run`,
  `GoalContext.send`) are cancelled when it is cancelled, times out or returns, and the server
  waits (bounded by ``cleanup_timeout_s``) for their terminal state before it publishes its own.
  A task awaiting `GoalHandle.result()` that is cancelled cancels the goal and waits for it.
- **Preemption waits for clean-up.** With ``preempt=True`` a new goal cancels the running one
  and is accepted only once the old handler has finished its clean-up (its ``finally`` blocks);
  if that takes longer than ``cleanup_timeout_s`` the new goal is rejected with that reason.
- **Robot time.** Goal timeouts run on the robot clock (`Clock.timeout`), with the clock's
  wall-clock backstop against a frozen sim. `GoalContext` has ``deadline_s``, ``remaining_s()``,
  ``sleep`` and ``wait_for`` bounded by the goal's deadline.
- **No result is lost.** The server keeps the last ``keep_results`` results and serves them on
  ``<action>/get_result``; the client fetches the result when the server's status says the goal
  ended but no result publication arrived, and polls while it waits.
- **No leaks.** A client's subscriptions and tasks are closed when its goals end and by
  `ActionClient.close`; the server's on `ActionServer.close`.
- The client fails the goal at once when the server's liveliness token vanishes.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import time
import uuid
from typing import Any, AsyncIterator, Awaitable, Callable, Generic, TypeVar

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
    ResultRequest,
)
from schemas.common import Header
from schemas.specs import ActionSpec

from services.common.aio import within
from services.common.bus import Bus, Fifo, QueryError, QueryTimeout, RequestError
from services.common.clock import Clock, DeadlineExceeded

log = logging.getLogger("elle.actions")
G = TypeVar("G", bound=BaseModel)
F = TypeVar("F", bound=BaseModel)
R = TypeVar("R", bound=BaseModel)

CLEANUP_TIMEOUT_S = 5.0
"""Default bound (robot time) on a cancelled goal's clean-up, children included."""
DEATH_GRACE_S = 0.5
"""After a server's liveliness token vanished, how long (wall seconds) its goals' results may
still arrive before the goals fail as lost with it."""
RESULT_POLL_S = 1.0
"""While waiting for a result, the client asks the server for it this often (wall seconds)."""


def _envelopes(spec: ActionSpec) -> tuple[type, type, type]:
    """The three parametrised envelopes of one action (server and client build the same)."""
    return GoalRequest[spec.Goal], Feedback[spec.Feedback], Result[spec.Result]  # type: ignore[name-defined]


def is_terminal(state: str) -> bool:
    return state in TERMINAL_STATES


class ActionFailed(Exception):
    """Raise in an action handler to fail the goal with a reason a person can read; ``result``
    may carry partial data."""

    def __init__(self, reason: str, result: Any = None):
        super().__init__(reason)
        self.reason = reason
        self.result = result


class GoalContext(Generic[F]):
    """What a running goal's handler gets besides the goal: its id, feedback, cancellation state,
    its robot-time deadline, and the means to start child goals that end with it."""

    def __init__(self, server: "ActionServer", goal_id: str, deadline_s: float | None):
        self._server = server
        self.goal_id = goal_id
        self.deadline_s = deadline_s
        self.cancel_requested = False
        self.started = False
        """Set when the handler's task takes its first step (a goal cancelled just after it was
        accepted may never start; its terminal state is published all the same)."""
        self.children: list[GoalHandle] = []
        self.partial: Any = None
        """What the handler leaves here (typically in a ``finally``) is the result of a goal that
        was cancelled or timed out: a drive says where it stopped."""

    @property
    def clock(self) -> Clock:
        return self._server.clock

    def feedback(self, fb: F) -> None:
        self._server._feedback(self.goal_id, fb)

    def remaining_s(self) -> float | None:
        """Robot seconds left before the goal's deadline (None: unbounded)."""
        return self.clock.remaining(self.deadline_s)

    async def sleep(self, dt_s: float) -> None:
        await self.clock.sleep(dt_s)

    async def wait_for(self, aw: Awaitable[Any], timeout_s: float | None = None, what: str = "step") -> Any:
        """``await aw`` bounded by ``timeout_s`` and by the goal's own deadline (robot time)."""
        rem = self.remaining_s()
        bound = timeout_s if rem is None else (rem if timeout_s is None else min(rem, timeout_s))
        return await self.clock.wait_for(aw, bound, what)

    async def send(self, client: "ActionClient", goal: Any, timeout_s: float | None = None) -> "GoalHandle":
        """Start a child goal; it is cancelled (and waited for) when this goal ends."""
        rem = self.remaining_s()
        t = timeout_s if timeout_s is not None else (rem if rem is not None else 60.0)
        handle = await client.send(goal, t)
        self.children.append(handle)
        return handle

    async def run(self, client: "ActionClient", goal: Any, timeout_s: float | None = None) -> Any:
        """Start a child goal and wait for its `Result` envelope (cancelled with this goal)."""
        handle = await self.send(client, goal, timeout_s)
        return await handle.result()


class ActionServer(Generic[G, F, R]):
    """Serves one action. ``concurrent=False`` (default) rejects a goal while another runs —
    robot hardware does one thing at a time — unless ``preempt=True``, which cancels the old one
    and waits for its clean-up first."""

    def __init__(
        self,
        bus: Bus,
        spec: ActionSpec,
        handler: Callable[[G, GoalContext[F]], Awaitable[R]],
        *,
        clock: Clock | None = None,
        concurrent: bool = False,
        preempt: bool = False,
        cleanup_timeout_s: float = CLEANUP_TIMEOUT_S,
        keep_results: int = 64,
    ):
        self.bus, self.spec = bus, spec
        self.service, self.name = spec.service, spec.name
        self.handler = handler
        self.clock = clock or bus.clock or Clock(None)
        self.concurrent, self.preempt = concurrent, preempt
        self.cleanup_timeout_s = cleanup_timeout_s
        self.GoalReq, self.FeedbackMsg, self.ResultMsg = _envelopes(spec)
        self.running: dict[str, asyncio.Task] = {}
        self.contexts: dict[str, GoalContext] = {}
        self.results: collections.OrderedDict[str, Any] = collections.OrderedDict()
        self.keep_results = keep_results
        self._admission = asyncio.Lock()
        self._early_cancels: dict[str, None] = {}  # cancels that came before their goal (insertion-ordered, bounded)
        self.publish_results = True  # tests turn the publication off to prove get_result
        k = bus.keys
        self._status_pub = bus.publisher(spec.key(k, "status"), ActionStatus)
        self._entities = [
            bus.serve(spec.key(k, "goal"), self.GoalReq, GoalResponse, self._on_goal),
            bus.serve(spec.key(k, "cancel"), CancelRequest, GoalResponse, self._on_cancel),
            bus.serve(spec.key(k, "get_result"), ResultRequest, self.ResultMsg, self._on_get_result),
        ]
        bus.action_servers.append(self)

    def _header(self) -> Header:
        return Header(stamp_s=self.clock.now())

    def _status(self, goal_id: str, state: GoalState, reason: str = "") -> None:
        self._status_pub.put(ActionStatus(header=self._header(), action=self.name, goal_id=goal_id, state=state, reason=reason))

    def _feedback(self, goal_id: str, fb: Any) -> None:
        key = self.spec.key(self.bus.keys, "feedback", goal_id)
        self.bus.publish(key, self.FeedbackMsg(header=self._header(), goal_id=goal_id, feedback=fb))

    def _result(self, goal_id: str, state: GoalState, reason: str = "", result: Any = None) -> None:
        msg = self.ResultMsg(header=self._header(), goal_id=goal_id, state=state, reason=reason, result=result)
        self.results[goal_id] = msg
        while len(self.results) > self.keep_results:
            self.results.popitem(last=False)
        if self.publish_results:
            self.bus.publish(self.spec.key(self.bus.keys, "result", goal_id), msg)
        self._status(goal_id, state, reason)

    async def _on_goal(self, req: Any) -> GoalResponse:
        async with self._admission:
            if req.goal_id in self.running or req.goal_id in self.results:
                raise RequestError(f"goal id {req.goal_id} was already used")
            if self._early_cancels.pop(req.goal_id, 0) is None:
                self._status(req.goal_id, "rejected", "cancelled before it started")
                return GoalResponse(goal_id=req.goal_id, accepted=False, reason="cancelled before it started")
            if self.running and not self.concurrent:
                if not self.preempt:
                    busy = ", ".join(self.running)
                    self._status(req.goal_id, "rejected", f"busy with goal {busy}")
                    return GoalResponse(goal_id=req.goal_id, accepted=False, reason=f"{self.name} is busy with goal {busy}")
                old = list(self.running.items())
                for gid, task in old:
                    self.contexts[gid].cancel_requested = True
                    task.cancel()
                try:  # wait for their clean-up, bounded in robot time
                    await self.clock.wait_for(asyncio.wait([t for _g, t in old]), self.cleanup_timeout_s, "preempted goal clean-up")
                except asyncio.TimeoutError:
                    pass
                pending = [g for g, t in old if not t.done()]
                if pending:
                    reason = (f"the preempted goal {', '.join(pending)} did not finish its clean-up within "
                              f"{self.cleanup_timeout_s:.1f} s")
                    self._status(req.goal_id, "rejected", reason)
                    return GoalResponse(goal_id=req.goal_id, accepted=False, reason=reason)
            deadline = self.clock.now() + req.timeout_s
            ctx = GoalContext(self, req.goal_id, deadline)
            task = asyncio.ensure_future(self._execute(req, ctx))
            self.running[req.goal_id] = task
            self.contexts[req.goal_id] = ctx
            task.add_done_callback(lambda _t, gid=req.goal_id, c=ctx: self._goal_task_done(gid, c))
            self._status(req.goal_id, "accepted")
            return GoalResponse(goal_id=req.goal_id, accepted=True)

    def _goal_task_done(self, gid: str, ctx: GoalContext) -> None:
        self.running.pop(gid, None)
        self.contexts.pop(gid, None)
        if not ctx.started:  # cancelled before its first step: _execute never ran, so say how it ended here
            self._result(gid, "canceled", "canceled before it started")

    async def _execute(self, req: Any, ctx: GoalContext) -> None:
        gid = req.goal_id
        ctx.started = True
        self._status(gid, "executing")
        state: GoalState = "succeeded"
        reason, result = "", None
        try:
            result = await self.clock.wait_for(self.handler(req.goal, ctx), req.timeout_s, f"{self.spec.title} goal {gid}")
        except DeadlineExceeded as exc:
            state, reason, result = "timed_out", str(exc), ctx.partial
        except asyncio.CancelledError:
            state, reason, result = "canceled", "canceled", ctx.partial
        except ActionFailed as exc:
            state, reason, result = "failed", exc.reason, exc.result
        except Exception as exc:
            log.exception("action %s goal %s crashed", self.name, gid)
            state, reason = "failed", f"internal error: {exc!r}"
        # children end with their parent, whatever the way it ended; then the parent's result
        await _end_children(ctx.children, self.cleanup_timeout_s)
        self._result(gid, state, reason, result)

    async def _on_cancel(self, req: CancelRequest) -> GoalResponse:
        task = self.running.get(req.goal_id)
        if task is None:
            if req.goal_id not in self.results:  # perhaps its goal request is still on its way: refuse it then
                self._early_cancels[req.goal_id] = None
                while len(self._early_cancels) > 256:
                    self._early_cancels.pop(next(iter(self._early_cancels)))
            return GoalResponse(goal_id=req.goal_id, accepted=False, reason="no such running goal")
        ctx = self.contexts.get(req.goal_id)
        if ctx is not None:
            ctx.cancel_requested = True
        task.cancel()
        return GoalResponse(goal_id=req.goal_id, accepted=True)

    async def _on_get_result(self, req: ResultRequest) -> Any:
        if req.goal_id in self.results:
            return self.results[req.goal_id]
        if req.goal_id in self.running:
            return self.ResultMsg(header=self._header(), goal_id=req.goal_id, state="executing", reason="still running")
        raise RequestError(f"unknown goal {req.goal_id} (the last {self.keep_results} results are kept)")

    async def cancel_all(self) -> None:
        tasks = list(self.running.values())
        for gid, t in list(self.running.items()):
            if gid in self.contexts:
                self.contexts[gid].cancel_requested = True
            t.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)

    async def close(self) -> None:
        await self.cancel_all()
        if self in self.bus.action_servers:
            self.bus.action_servers.remove(self)
        for e in self._entities:
            self.bus.undeclare(e)
        self._status_pub.close()


async def _end_children(children: list["GoalHandle"], bound_s: float) -> None:
    live = [h for h in children if not h.done()]
    if not live:
        return
    await asyncio.gather(*(h.cancel(wait_s=bound_s) for h in live), return_exceptions=True)


class GoalHandle(Generic[F, R]):
    """A sent goal: ``await result()``, the ``feedback`` queue, ``await cancel()``."""

    def __init__(self, client: "ActionClient", goal_id: str, timeout_s: float):
        self.client = client
        self.goal_id = goal_id
        self.timeout_s = timeout_s
        self.feedback: asyncio.Queue = asyncio.Queue(maxsize=256)
        self._done: asyncio.Future = asyncio.get_running_loop().create_future()
        self._subs: list[Any] = []
        self._watcher: asyncio.Task | None = None
        self._terminal_seen = asyncio.Event()

    def _finish(self, res: Any) -> None:
        if not self._done.done():
            self._done.set_result(res)
        for s in self._subs:
            s.close()
        self._subs.clear()
        if self._watcher is not None and self._watcher is not asyncio.current_task():
            self._watcher.cancel()
        self.client._handles.pop(self.goal_id, None)

    def done(self) -> bool:
        return self._done.done()

    def add_done_callback(self, fn: Callable[["GoalHandle"], Any]) -> None:
        """Call ``fn(handle)`` on the loop once the goal has ended (at once if it has)."""
        self._done.add_done_callback(lambda _f: fn(self))

    async def result(self) -> Any:
        """The `Result` envelope (``state`` says how it ended). If the task awaiting it is
        cancelled, the goal is cancelled too and waited for (bounded) before the cancellation
        goes on."""
        try:
            return await asyncio.shield(self._done)
        except asyncio.CancelledError:
            if not self._done.done():
                with contextlib.suppress(Exception):
                    await asyncio.shield(self.cancel(wait_s=self.client.cleanup_timeout_s))
            raise

    async def cancel(self, timeout: float = 2.0, *, wait_s: float | None = None) -> Any:
        """Ask the server to cancel; with ``wait_s``, wait (robot time) for the terminal result
        and return it (None if it did not come)."""
        if self._done.done():
            return self._done.result()
        # a lost cancel leaves the goal running (moving the robot): ask again once when it matters
        for attempt in range(2 if wait_s is not None else 1):
            try:
                await self.client.bus.query(self.client.spec.key(self.client.bus.keys, "cancel"),
                                            CancelRequest(goal_id=self.goal_id), GoalResponse, timeout=timeout)
                break
            except QueryError as exc:
                log.warning("cancel of %s (attempt %d): %s", self.goal_id, attempt + 1, exc)
                if self._done.done() or not self.client.server_alive:
                    break
        if wait_s is None:
            return None
        try:
            return await self.client.clock.wait_for(asyncio.shield(self._done), wait_s, f"clean-up of goal {self.goal_id}")
        except asyncio.TimeoutError:
            fetched = await self.client._fetch_result(self)
            if fetched is not None:
                return fetched
            log.warning("goal %s did not end within %.1f s of its cancel", self.goal_id, wait_s)
            return None


class ActionClient(Generic[G, F, R]):
    """Sends goals of one action (see the module docstring). Close it with `close()`."""

    def __init__(self, bus: Bus, spec: ActionSpec, *, clock: Clock | None = None,
                 cleanup_timeout_s: float = CLEANUP_TIMEOUT_S):
        self.bus, self.spec = bus, spec
        self.service, self.name = spec.service, spec.name
        self.clock = clock or bus.clock or Clock(None)
        self.cleanup_timeout_s = cleanup_timeout_s
        self.GoalReq, self.FeedbackMsg, self.ResultMsg = _envelopes(spec)
        self._handles: dict[str, GoalHandle] = {}
        self._death_tasks: set[asyncio.Task] = set()
        self.server_alive = False
        self._closed = False
        self._live_sub = bus.watch_liveliness(bus.keys.live(spec.service), self._on_liveliness)
        self._status_sub = bus.subscribe(spec.key(bus.keys, "status"), ActionStatus, Fifo(256), self._on_status)

    def _on_liveliness(self, key: str, alive: bool) -> None:
        self.server_alive = alive
        if not alive:
            for handle in list(self._handles.values()):
                if not handle.done():
                    task = asyncio.ensure_future(self._fail_unless_ended(handle))
                    self._death_tasks.add(task)
                    task.add_done_callback(self._death_tasks.discard)

    async def _fail_unless_ended(self, handle: GoalHandle) -> None:
        """The server's token vanished: its goals are lost, unless their results are still on their
        way. A service stopping ends its goals and publishes their results before its session
        closes, but the token's loss and the data come on separate paths and the loss can come
        first: wait ``DEATH_GRACE_S`` (wall) for a result, then fail the goal."""
        with contextlib.suppress(asyncio.TimeoutError):
            await within(asyncio.shield(handle._done), DEATH_GRACE_S)
        handle._finish(self.ResultMsg(goal_id=handle.goal_id, state="failed",
                                      reason=f"server {self.service} died (liveliness token gone)"))

    def _on_status(self, st: ActionStatus) -> None:
        h = self._handles.get(st.goal_id)
        if h is not None and is_terminal(st.state):
            h._terminal_seen.set()

    async def _fetch_result(self, handle: GoalHandle) -> Any:
        """Ask the server for a goal's result (the publication may have been lost)."""
        try:
            res = await self.bus.query(self.spec.key(self.bus.keys, "get_result"), ResultRequest(goal_id=handle.goal_id),
                                       self.ResultMsg, timeout=2.0)
        except QueryError:
            return None
        if is_terminal(res.state):
            handle._finish(res)
            return res
        return None

    async def send(self, goal: G, timeout_s: float = 60.0, *, accept_timeout_s: float = 10.0) -> GoalHandle:
        """Send a goal; returns its handle once accepted. A rejected goal's handle is already done
        with state ``rejected`` and the server's reason. ``timeout_s`` is robot time."""
        if self._closed:
            raise RuntimeError(f"action client {self.spec.title} is closed")
        gid = uuid.uuid4().hex[:12]
        handle: GoalHandle = GoalHandle(self, gid, timeout_s)
        k = self.bus.keys

        def on_feedback(msg: Any) -> None:
            if handle.feedback.full():
                handle.feedback.get_nowait()
            handle.feedback.put_nowait(msg.feedback)

        handle._subs.append(self.bus.subscribe(self.spec.key(k, "feedback", gid), self.FeedbackMsg, Fifo(256), on_feedback))
        handle._subs.append(self.bus.subscribe(self.spec.key(k, "result", gid), self.ResultMsg, Fifo(4), handle._finish))
        self._handles[gid] = handle
        try:
            resp = await self.bus.query(self.spec.key(k, "goal"), self.GoalReq(goal_id=gid, timeout_s=timeout_s, goal=goal),
                                        GoalResponse, timeout=accept_timeout_s)
        except QueryTimeout as exc:  # nobody took it: say whom (the reason reaches the user)
            handle._finish(self.ResultMsg(goal_id=gid, state="rejected", reason=f"{self.service} did not take the goal: {exc.reason}"))
            return handle
        except QueryError as exc:
            handle._finish(self.ResultMsg(goal_id=gid, state="rejected", reason=exc.reason))
            return handle
        except BaseException:
            # cancelled while the server decided: it may have accepted the goal, which would then
            # run on with nobody to stop it (a stop pressed just after a goal was sent) — cancel
            # it by its id and wait for its clean-up, shielded, before the cancellation goes on
            with contextlib.suppress(BaseException):
                await asyncio.shield(self._cancel_unanswered(handle))
            raise
        if not resp.accepted:
            handle._finish(self.ResultMsg(goal_id=gid, state="rejected", reason=resp.reason))
            return handle
        if not handle.done():
            handle._watcher = asyncio.ensure_future(self._watch(handle))
        return handle

    async def _cancel_unanswered(self, handle: GoalHandle) -> None:
        """Cancel a goal whose sending was cancelled before the server's answer came. If the
        server had accepted it (the cancel finds it running), wait (robot time, bounded by
        ``cleanup_timeout_s``) for its terminal result like any cancelled goal: a parent cancelled
        just after it started a child must not end before the child's clean-up (the contract
        test's race, CI at 85aa0c0). A goal the server never ran ends ``rejected``."""
        try:
            resp = await self.bus.query(self.spec.key(self.bus.keys, "cancel"), CancelRequest(goal_id=handle.goal_id),
                                        GoalResponse, timeout=2.0)
        except QueryError as exc:
            log.warning("cancel of %s (sending was cancelled): %s", handle.goal_id, exc)
            resp = None
        if resp is not None and resp.accepted:
            try:
                await self.clock.wait_for(asyncio.shield(handle._done), self.cleanup_timeout_s,
                                          f"clean-up of goal {handle.goal_id}")
            except asyncio.TimeoutError:
                if await self._fetch_result(handle) is None:
                    log.warning("goal %s did not end within %.1f s of its cancel", handle.goal_id, self.cleanup_timeout_s)
        elif resp is not None:  # not running: it may have ended already (its result is kept), or never started
            await self._fetch_result(handle)
        handle._finish(self.ResultMsg(goal_id=handle.goal_id, state="rejected", reason="sending was cancelled"))

    async def _watch(self, handle: GoalHandle) -> None:
        """Until the goal ends: fetch its result when the status says it ended (or every
        RESULT_POLL_S), and past its robot-time timeout (the server enforces it; this is the
        backstop for a hung server) cancel it and fail it ``timed_out``."""
        deadline = self.clock.now() + handle.timeout_s + 1.0
        wall_deadline = time.monotonic() + 4.0 * handle.timeout_s + 10.0  # frozen-clock backstop
        try:
            while not handle.done():
                with contextlib.suppress(asyncio.TimeoutError):
                    await within(handle._terminal_seen.wait(), RESULT_POLL_S)
                if handle.done():
                    return
                if handle._terminal_seen.is_set():
                    await asyncio.sleep(0.05)  # give the publication a moment, then ask
                    if handle.done():
                        return
                res = await self._fetch_result(handle)
                if res is not None:
                    return
                if self.clock.now() > deadline or time.monotonic() > wall_deadline:
                    with contextlib.suppress(Exception):
                        await handle.cancel()
                    handle._finish(self.ResultMsg(goal_id=handle.goal_id, state="timed_out",
                                                  reason=f"no result within {handle.timeout_s:.1f} s"))
                    return
        except asyncio.CancelledError:
            pass

    async def run(self, goal: G, timeout_s: float = 60.0) -> Any:
        """Send and wait for the `Result` envelope (cancelling the goal if cancelled)."""
        handle = await self.send(goal, timeout_s)
        return await handle.result()

    @contextlib.asynccontextmanager
    async def goal(self, goal: G, timeout_s: float = 60.0) -> AsyncIterator[GoalHandle]:
        """``async with client.goal(g) as h:`` — on the way out (normally, by an exception or a
        cancellation) the goal is cancelled if it still runs, and waited for (bounded)."""
        handle = await self.send(goal, timeout_s)
        try:
            yield handle
        finally:
            if not handle.done():
                await asyncio.shield(handle.cancel(wait_s=self.cleanup_timeout_s))

    def resources(self) -> dict[str, int]:
        """What this client holds now (the no-leak test counts it)."""
        subs = sum(len(h._subs) for h in self._handles.values()) + (0 if self._closed else 1)
        tasks = sum(1 for h in self._handles.values() if h._watcher is not None and not h._watcher.done())
        return {"handles": len(self._handles), "subscriptions": subs, "tasks": tasks}

    async def close(self, *, cancel_goals: bool = True) -> None:
        """Cancel (and wait for) the goals still running, and undeclare everything."""
        if self._closed:
            return
        if cancel_goals:
            await _end_children(list(self._handles.values()), self.cleanup_timeout_s)
        for h in list(self._handles.values()):
            h._finish(self.ResultMsg(goal_id=h.goal_id, state="canceled", reason="client closed"))
        self._closed = True
        self._status_sub.close()
        self.bus.undeclare(self._live_sub)
