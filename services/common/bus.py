"""The Bus: one Zenoh session per process, typed pub/sub, queries and liveliness on asyncio.

Zenoh calls our callbacks on its own threads. A callback here only copies the payload out of the
sample and hands it to the asyncio loop with ``loop.call_soon_threadsafe``; it never blocks and
never calls the Zenoh API. Decoding and validation happen on the loop, where a bad payload is
dropped, counted and logged once per key per interval: the service keeps running.

    async with Bus(BusOptions(connect=["tcp/127.0.0.1:7447"])) as bus:
        odom = bus.subscribe(bus.keys.base_odom, Odometry, Latest())
        bus.publish(bus.keys.base_cmd_vel, BaseCmdVel(linear_mps=0.2))
        print(await odom.get(timeout=1.0))
"""

from __future__ import annotations

import asyncio
import collections
import inspect
import logging
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Awaitable, Callable, Generic, Literal, TypeVar

import zenoh
from pydantic import BaseModel, Field

from schemas.codec import MAX_PAYLOAD_BYTES, DecodeError, Message, decode, encode
from schemas.common import ErrorReply
from schemas.keys import DEFAULT_NAMESPACE, Keys

from services.common.aio import within
from services.common.security import Credentials

log = logging.getLogger("elle.bus")
M = TypeVar("M", bound=Message)
Q = TypeVar("Q", bound=Message)
P = TypeVar("P", bound=Message)

DECODE_LOG_INTERVAL_S = 5.0
BIG_PAYLOAD_BYTES = 1024 * 1024
"""Payloads from this size are put with congestion control BLOCK: Zenoh's default (DROP, after 1 ms
for a message, 50 ms for its fragments) silently lost 50 MB puts and 2 of 5 back-to-back 5 MB ones
(issue 14). A put beyond `schemas.codec.MAX_PAYLOAD_BYTES` (64 MB) is refused, with the reason
(`PayloadTooLarge`): no subscriber would decode it."""


MAX_KEY_CHARS = 1024
"""No key this stack uses is near this long; a longer one (e.g. built from a wire value) is refused
before it reaches Zenoh, which panics (and poisons the session) on a message it cannot write."""


def _check_key(key: str) -> None:
    if len(key) > MAX_KEY_CHARS:
        raise ValueError(f"key of {len(key)} characters refused (at most {MAX_KEY_CHARS}): {key[:80]}...")


class PayloadTooLarge(ValueError):
    """A message too large to publish (the codec's bound, which every decoder enforces)."""
LATEST_INBOX = 256
"""A `Latest` subscription's samples waiting for the loop (all decoded and counted; the newest
delivered); beyond this the oldest are superseded undecoded."""


class BusOptions(BaseModel):
    """How a process joins the Zenoh network. Defaults: a client of the supervisor's router on
    loopback, multicast scouting off, listening on nothing.

    Client, not peer (DESIGN.md says peer): with peer-to-peer gossip, a peer that has just joined
    is not forwarded to by the router until its direct links are up, so a CLI's first put or
    query is lost about half the time (measured: 5 of 10 puts right after open as a peer, 10 of
    10 as a client). Clients route everything through the router: one more hop, no such window.
    """

    namespace: str = DEFAULT_NAMESPACE
    mode: str = Field("client", pattern="^(peer|client|router)$")
    connect: list[str] = ["tcp/127.0.0.1:7447"]
    listen: list[str] = []
    connect_timeout_s: float = 10.0
    shared_memory: bool = Field(
        default_factory=lambda: os.environ.get("ELLE_ZENOH_SHM", "0") == "1",
        description="Zenoh's shared-memory transport (off by default; ELLE_ZENOH_SHM=1 turns it on). On, every "
        "session that sends a payload of 3 KB or more (Zenoh's message_size_threshold, 3072 B) allocates a 16 MiB "
        "pool that every process receiving from it maps: each new client session grew every process by ~12-23 MB "
        "for good (issue 14, measured by `elle bench bus`'s session section). Off, payloads go over the TCP link.")
    credentials: Credentials | None = Field(default_factory=Credentials.from_env, description=(
        "the certificate this session presents (mutual TLS, services.common.security); default "
        "$ELLE_SECURE_DIR / $ELLE_IDENTITY, none when unset"))
    access_control: dict | None = Field(None, description="a router's Zenoh access_control section (the secure stack)")
    block_close_s: float | None = Field(
        default_factory=lambda: float(os.environ["ELLE_ZENOH_BLOCK_CLOSE_S"]) if os.environ.get("ELLE_ZENOH_BLOCK_CLOSE_S") else None,
        gt=0, description="seconds a BLOCK put may wait on a full link queue before Zenoh closes that link, losing "
        "what is in flight on it (`transport/link/tx/queue/congestion_control/block/wait_before_close`; None: "
        "Zenoh's 5 s; $ELLE_ZENOH_BLOCK_CLOSE_S). Longer: a stalled process loses less, but holds up its "
        "publishers' BLOCK traffic as long (see Bus._on_transport)")

    def zenoh_config(self) -> zenoh.Config:
        import json

        conf = zenoh.Config()
        if self.credentials is not None:  # the secure stack: mTLS, and the router's access control
            for path, value in self.credentials.zenoh_settings(self.mode).items():
                conf.insert_json5(path, json.dumps(value))
        if self.access_control is not None:
            conf.insert_json5("access_control", json.dumps(self.access_control))
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("connect/endpoints", json.dumps(self.connect))
        if self.mode != "client":
            conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/shared_memory/enabled", "true" if self.shared_memory else "false")
        if self.block_close_s is not None:
            conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                              str(int(self.block_close_s * 1e6)))
        if self.mode != "router" and self.connect:
            conf.insert_json5("connect/timeout_ms", json.dumps(int(self.connect_timeout_s * 1000)))
            conf.insert_json5("connect/exit_on_failure", "true")
        return conf


class QueryError(RuntimeError):
    """A query that got no usable answer: the server refused (``reason``), or nobody answered."""

    def __init__(self, key: str, reason: str):
        self.key = key
        self.reason = reason
        super().__init__(f"query {key}: {reason}")


class QueryTimeout(QueryError):
    pass


class RequestError(Exception):
    """Raise in a query handler to refuse a request with a reason a person can read."""


class StaleInput(RuntimeError):
    """An input has no sample, or only one older than the bound asked for (robot time): what
    depends on it must stop. ``reason`` is for a person."""

    def __init__(self, key: str, age_s: float | None, max_age_s: float, detail: str = ""):
        self.key, self.age_s, self.max_age_s = key, age_s, max_age_s
        if age_s is None:
            self.reason = f"no sample on {key} yet (needs one no older than {max_age_s:.2f} s)"
        else:
            self.reason = f"{key} is stale: last sample {age_s:.2f} s old (bound {max_age_s:.2f} s, robot time)"
        self.detail = detail  # for the log, not the person: where the time went (`Subscription.staleness_detail`)
        super().__init__(self.reason + (f" [{detail}]" if detail else ""))


@dataclass
class Latest:
    """Keep only the newest sample (sensor streams); older unread ones are superseded."""


@dataclass
class Fifo:
    """Bounded FIFO (commands, clicks): when full, the oldest sample is dropped and counted."""

    maxsize: int = 64


QueuePolicy = Latest | Fifo


@dataclass
class BusCounters:
    msgs_in: int = 0
    msgs_out: int = 0
    dropped: int = 0
    decode_errors: int = 0
    handler_errors: int = 0
    last_error: str = ""
    refused_out: int = 0  # puts refused (too large)
    big_out: int = 0  # big puts sent with congestion control BLOCK
    refused_queries: int = 0  # queries refused by admission (too large, too many in flight)
    link_losses: int = 0  # transports to the router (or a peer) closed under this session (see Bus._on_transport)
    closed_out: int = 0  # puts after the bus began to close (a callback still running at shutdown): dropped
    decode_errors_by_key: dict[str, int] = field(default_factory=lambda: collections.defaultdict(int))


@dataclass
class _Admission:
    """A queryable's bounds: requests in flight, and request size."""

    key: str
    max_in_flight: int | None
    max_request_bytes: int | None
    in_flight: int = 0

    def refusal(self, size: int) -> str | None:
        if self.max_request_bytes is not None and size > self.max_request_bytes:
            return (f"refused: the request is {size / 1e6:.1f} MB, {self.key} takes at most "
                    f"{self.max_request_bytes / 1e6:.1f} MB")
        if self.max_in_flight is not None and self.in_flight >= self.max_in_flight:
            return (f"busy: {self.in_flight} requests on {self.key} are being handled (at most {self.max_in_flight}); "
                    "ask again later")
        return None


class Subscription(Generic[M]):
    """A typed subscription. ``await sub.get()`` for the next message; ``sub.latest`` for the last
    decoded one; ``async for msg in sub``; or a callback given to `Bus.subscribe`."""

    def __init__(self, bus: "Bus", key: str, model: type[M], policy: QueuePolicy, max_age_s: float | None = None):
        self.bus = bus
        self.key = key
        self.model = model
        self.policy = policy
        self.max_age_s = max_age_s
        self.latest: M | None = None
        self.latest_key: str | None = None
        self.latest_stamp_s: float | None = None  # robot time of the latest sample (its header stamp, else arrival)
        self.latest_arrival_wall: float | None = None  # time.monotonic() when it was decoded
        self.received = 0
        self.dropped = 0
        self.decode_errors = 0
        self._queue: collections.deque[M] = collections.deque()
        self._waiters: collections.deque[asyncio.Future] = collections.deque()
        self._zsub: Any = None
        self._closed = False
        self._sync_cb: Callable[[M], Any] | None = None
        self._task: asyncio.Task | None = None
        # the Zenoh-thread side: samples wait here, and at most one drain is scheduled on the loop
        self._inbox: collections.deque[tuple[str, str, bytes]] = collections.deque()
        self._inbox_lock = threading.Lock()
        self._drain_scheduled = False
        self._inbox_dropped = 0

    # called on a Zenoh thread: queue the sample and wake the loop once per batch, not per sample.
    # One loop wake-up per sample made a busy service's self-pipe fill at speed max (the sim clock
    # alone is 2,000 msg/s there): the pipe then refused the signal wake-up byte and SIGTERM was lost.
    def _offer(self, key: str, enc: str, data: bytes) -> None:
        with self._inbox_lock:
            if isinstance(self.policy, Fifo):
                if len(self._inbox) >= max(1, self.policy.maxsize):  # a real bound: oldest out, counted
                    self._inbox.popleft()
                    self._inbox_dropped += 1
            elif len(self._inbox) >= LATEST_INBOX:  # superseded by design; bounded memory
                self._inbox.popleft()
            self._inbox.append((key, enc, data))
            if self._drain_scheduled:
                return
            self._drain_scheduled = True
        self.bus._hand_over(self._drain)

    def _drain(self) -> None:
        with self._inbox_lock:
            items = list(self._inbox)
            self._inbox.clear()
            self._drain_scheduled = False
            dropped, self._inbox_dropped = self._inbox_dropped, 0
        if dropped:
            self.dropped += dropped
            self.bus.counters.dropped += dropped
        for key, enc, data in items:
            self._push(key, enc, data)

    # called on the loop thread: decode at once, so every bad payload is counted when it arrives
    def _push(self, key: str, enc: str, data: bytes) -> None:
        if self._closed:
            return
        self.bus.counters.msgs_in += 1
        msg = self._decode(key, enc, data)
        if msg is None:
            return
        if self._sync_cb is not None:
            try:
                self._sync_cb(msg)
            except Exception as exc:
                self.bus._count_handler_error(self.key, exc)
            return
        while self._waiters:  # someone is waiting, so the queue is empty: hand it over directly
            fut = self._waiters.popleft()
            if not fut.done():
                fut.set_result(msg)
                return
        if isinstance(self.policy, Latest):
            self._queue.clear()  # superseded by design, not counted as dropped
        self._queue.append(msg)
        if isinstance(self.policy, Fifo) and len(self._queue) > self.policy.maxsize:
            self._queue.popleft()
            self.dropped += 1
            self.bus.counters.dropped += 1

    def _decode(self, key: str, enc: str, data: bytes) -> M | None:
        try:
            msg = decode(self.model, data, key=key, encoding=enc)
        except DecodeError as exc:
            self.decode_errors += 1
            self.bus._count_decode_error(key, exc)
            return None
        self.received += 1
        self.latest = msg
        self.latest_key = key
        header = getattr(msg, "header", None)
        stamp = getattr(header, "stamp_s", 0.0) if header is not None else 0.0
        self.latest_stamp_s = float(stamp) if stamp else self.bus.now()
        self.latest_arrival_wall = time.monotonic()
        return msg

    # -- staleness (robot time) -------------------------------------------------------------------
    def age_s(self) -> float | None:
        """Robot seconds since the latest sample was stamped (None: nothing received yet)."""
        if self.latest_stamp_s is None:
            return None
        return max(0.0, self.bus.now() - self.latest_stamp_s)

    def is_fresh(self, max_age_s: float | None = None) -> bool:
        bound = self.max_age_s if max_age_s is None else max_age_s
        age = self.age_s()
        return age is not None and (bound is None or age <= bound)

    def fresh(self, max_age_s: float | None = None) -> M:
        """The latest sample if it is no older than ``max_age_s`` (default: the subscription's
        bound) in robot time; else raises `StaleInput`. Fail closed: use this, not ``latest``,
        for anything that moves the robot."""
        bound = self.max_age_s if max_age_s is None else max_age_s
        if bound is None:
            raise ValueError(f"no staleness bound for {self.key}: pass max_age_s")
        age = self.age_s()
        if age is None or age > bound or self.latest is None:
            raise StaleInput(self.key, age, bound, self.staleness_detail())
        return self.latest

    def staleness_detail(self) -> str:
        """Where a stale input's time went, for the log: wall seconds since its latest sample was
        decoded and since the robot clock last ticked (samples that stopped arriving, vs a clock
        that ran on while this process's loop was held up), and how many were received."""
        now = time.monotonic()
        tick = self.bus.clock.last_tick_wall if self.bus.clock is not None else None
        parts = [f"{self.received} received"]
        if self.latest_arrival_wall is not None:
            parts.append(f"the latest decoded {now - self.latest_arrival_wall:.2f} s ago (wall)")
        if tick is not None:
            parts.append(f"the clock's last tick {now - tick:.2f} s ago (wall)")
        return ", ".join(parts)

    async def wait_fresh(self, timeout_s: float, max_age_s: float | None = None) -> M:
        """Wait (robot time) until a sample no older than the bound exists."""
        bound = self.max_age_s if max_age_s is None else max_age_s
        if self.is_fresh(bound):
            return self.latest  # type: ignore[return-value]
        try:
            return await self.wait_for(lambda _m: self.is_fresh(bound), timeout_s)
        except asyncio.TimeoutError:
            raise StaleInput(self.key, self.age_s(), bound if bound is not None else timeout_s) from None

    def get_nowait(self) -> M | None:
        """The next queued message, or None if none is queued."""
        if self._queue:
            return self._queue.popleft()
        return None

    async def get(self, timeout: float | None = None) -> M:
        """Wait for the next message; raises `asyncio.TimeoutError` after ``timeout`` seconds.

        A bare future and a timer, not ``asyncio.wait_for``: the message is handed to the waiter
        in the same loop iteration that decoded it (wait_for would add a task and two hops).
        """
        if self._queue:
            return self._queue.popleft()
        loop = asyncio.get_running_loop()
        fut: asyncio.Future = loop.create_future()
        self._waiters.append(fut)
        timer = None
        if timeout is not None:
            timer = loop.call_later(timeout, lambda: fut.done() or fut.set_exception(asyncio.TimeoutError()))
        try:
            return await fut
        finally:
            if timer is not None:
                timer.cancel()
            if not fut.done():
                fut.cancel()
            if fut in self._waiters:  # timed out or cancelled: still queued (a served waiter was popped)
                self._waiters.remove(fut)

    async def wait_for(self, predicate: Callable[[M], bool], timeout: float) -> M:
        """Wait until a message satisfies ``predicate``; ``timeout`` is in robot time when the bus
        has a clock (services' buses do), with the clock's wall backstop against a frozen sim.
        Raises `asyncio.TimeoutError` (a `DeadlineExceeded` with a clock)."""

        async def _loop() -> M:
            while True:
                msg = await self.get()
                if predicate(msg):
                    return msg

        if self.bus.clock is not None:
            return await self.bus.clock.wait_for(_loop(), timeout, f"waiting on {self.key}")
        return await within(_loop(), timeout)

    def __aiter__(self):
        return self

    async def __anext__(self) -> M:
        if self._closed:
            raise StopAsyncIteration
        return await self.get()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._task is not None:
            self._task.cancel()
        if self._zsub is not None:
            try:
                self._zsub.undeclare()
            except Exception:  # session may already be closed
                pass
        self.bus._subs.discard(self)


Lane = Literal["safety", "control", "data", "bulk"]
LANES: dict[str, Any] = {
    "safety": zenoh.Priority.REAL_TIME,  # the estop's state, a gate's stop
    "control": zenoh.Priority.INTERACTIVE_HIGH,  # the clock, hardware states and commands, wrenches, leases, heartbeats
    "data": zenoh.Priority.DATA,  # Zenoh's default: everything else
    "bulk": zenoh.Priority.DATA_LOW,  # camera images, and every big payload (BIG_PAYLOAD_BYTES)
}
"""A publisher's lane is its Zenoh priority. Each Zenoh link has one transmission queue per priority
and drains the higher ones first, so camera frames (0.3-0.9 MB each, many 64 KB batches) fill only
the bulk queue. In one lane, when a consumer reads its link slowly (a CPU-starved process), the
queue towards it fills with frame fragments and the small DROP-policy samples behind them are
dropped in runs: `elle bench lanes` lost 26 % of a 50 Hz state that way, in holes of up to 0.3 s,
and none on lanes. In the stack under load the same holes stopped a grasp on a stale arm state
(0.21 s, bound 0.2 s: CI, stop 27) and cut 0.1 s out of both the arm's state and the odometry
while the interface took stereo frames (session 22). Within a lane samples keep their order;
across lanes a later sample may overtake, so a lane is chosen per stream, never per message."""


class Publisher(Generic[M]):
    """A typed publisher on one key. ``matching`` tells whether anyone subscribes (so sensors can
    render only on demand). ``lane``: its Zenoh priority (`LANES`)."""

    def __init__(self, bus: "Bus", key: str, model: type[M], block: bool = False, lane: Lane = "data"):
        self.bus = bus
        self.key = key
        self.model = model
        kwargs: dict[str, Any] = {"encoding": zenoh.Encoding(model.zenoh_encoding()), "priority": LANES[lane]}
        if block:  # events a client waits for (statuses, clicks): wait for room on the link, never drop
            kwargs["congestion_control"] = zenoh.CongestionControl.BLOCK
        self._pub = bus.session.declare_publisher(key, **kwargs)
        self._matching: bool | None = None
        self._listener: Any = None

    def put(self, msg: M) -> None:
        if not isinstance(msg, self.model):
            raise TypeError(f"{self.key} publishes {self.model.__name__}, not {type(msg).__name__}")
        self.put_bytes(encode(msg))

    def put_bytes(self, payload: bytes) -> None:
        """Publish already-encoded bytes (benchmarks, bad-payload tests). After the bus began to
        close (a liveliness callback or a timer still running at shutdown) the put is dropped and
        counted, not raised from an undeclared publisher."""
        if self.bus.closing:
            self.bus.counters.closed_out += 1
            return
        if len(payload) >= BIG_PAYLOAD_BYTES:
            self.bus._put_big(self.key, payload, self.model.zenoh_encoding())
            return
        self._pub.put(payload)
        self.bus.counters.msgs_out += 1

    @property
    def matching(self) -> bool:
        """Whether any subscriber matches this key now. The first call asks Zenoh and declares a
        matching listener; later calls read the cached state it keeps up to date (cheap enough
        to ask before building every message)."""
        if self._listener is None:
            try:
                self._matching = bool(self._pub.matching_status.matching)

                def on_status(status: Any) -> None:  # Zenoh thread: hand the flag over, nothing else
                    try:
                        flag = bool(status.matching)
                    except Exception:
                        return
                    self.bus._hand_over(self._set_matching, flag)

                self._listener = self._pub.declare_matching_listener(zenoh.handlers.Callback(on_status, indirect=False))
            except Exception:
                return True
        return bool(self._matching)

    def _set_matching(self, flag: bool) -> None:
        self._matching = flag

    def close(self) -> None:
        for entity in (self._listener, self._pub):
            self.bus.undeclare(entity)
        self._listener = None


class Bus:
    """One Zenoh session, bridged to the running asyncio loop. Use as ``async with``."""

    def __init__(self, options: BusOptions | None = None, *, name: str = "client"):
        self.options = options or BusOptions()
        self.name = name
        self.keys = Keys(self.options.namespace)
        self.counters = BusCounters()
        self.session: Any = None
        self.closing = False  # close() has begun: puts are dropped (counters.closed_out)
        self.loop: asyncio.AbstractEventLoop | None = None
        self._subs: set[Subscription] = set()
        self._declared: list[Any] = []
        self._transport_listener: Any = None
        self._tasks: set[asyncio.Task] = set()
        self._decode_log_at: dict[str, float] = {}
        self._handler_log_at: dict[str, float] = {}
        self.clock: Any = None  # a services.common.clock.Clock once the owner makes one (robot time)
        self.io: Any = None  # the owner's services.common.io.ServiceIO: keys outside it are refused / logged
        self.io_strict = False
        self.undeclared: set[str] = set()
        self.action_servers: list[Any] = []  # services.common.actions.ActionServer on this bus: the owner ends their goals before it closes

    def _check_io(self, kind: str, key: str) -> None:
        """Keys a service touches must be in its declaration (services.common.io)."""
        if self.io is None:
            return
        prefix = self.keys.ns + "/"
        rel = key[len(prefix):] if key.startswith(prefix) else key
        if self.io.allows(kind, rel):
            return
        msg = f"{self.name}: {kind} {rel!r} is not in its ServiceIO declaration (services/{self.name}/io.py)"
        if self.io_strict:
            from services.common.io import UndeclaredKey

            raise UndeclaredKey(msg)
        if (kind, rel) not in self.undeclared:
            self.undeclared.add((kind, rel))  # type: ignore[arg-type]
            log.error("%s", msg)

    def now(self) -> float:
        """Robot time: the clock's if the bus has one, else wall time."""
        return self.clock.now() if self.clock is not None else time.time()

    # -- lifecycle ----------------------------------------------------------------------------
    async def open(self) -> "Bus":
        self.loop = asyncio.get_running_loop()
        self.closing = False
        conf = self.options.zenoh_config()
        # zenoh.open blocks while it connects; keep the loop responsive meanwhile
        self.session = await asyncio.to_thread(zenoh.open, conf)
        if self.options.mode != "router":  # a router's clients come and go (every `elle status`): not losses
            try:
                self._transport_listener = self.session.info.declare_transport_events_listener(self._on_transport, history=False)
            except Exception as exc:  # an older zenoh-python: the losses stay uncounted
                log.warning("no transport events (%s): link losses will not be counted", exc)
        return self

    # called on a Zenoh thread
    def _on_transport(self, event: Any) -> None:
        """A transport of this session closed (``DELETE``): whatever was queued on it is lost.
        Zenoh's router closes a link whose queue a BLOCK put has waited on for
        ``transport/link/tx/queue/congestion_control/block/wait_before_close`` (5 s): a process
        not scheduled for 5 s (SIGSTOP, a loaded machine) then silently loses every BLOCK message
        in flight to it — measured: 2,000 x 20 kB puts to a subscriber stopped 8 s, 10 arrived;
        5 MB puts: 0 of 10 — and its link is made again at once. Counted here (the heartbeat's
        ``link_losses``) and logged, so the loss is no longer invisible."""
        if self.session is None or not str(getattr(event, "kind", "")).upper().endswith("DELETE"):
            return
        if str(getattr(getattr(event, "transport", None), "whatami", "")).lower() in ("router", "peer"):
            self.counters.link_losses += 1
            zid = str(getattr(getattr(event, "transport", None), "zid", "?"))
            self._hand_over(log.warning, "lost the link to %s (%d so far): messages in flight on it are lost; "
                            "Zenoh makes it again", zid[:16], self.counters.link_losses)

    async def close(self) -> None:
        self.closing = True
        listener, self._transport_listener = self._transport_listener, None
        if listener is not None:
            try:
                listener.undeclare()
            except Exception:
                pass
        for sub in list(self._subs):
            sub.close()
        for task in list(self._tasks):
            task.cancel()
        # reverse order: a service's liveliness token (declared after its setup) goes first, so its
        # clients and monitors hear of the stop before its queryables vanish. The token's loss can
        # overtake the last results the service published on its way out (a declaration's path):
        # an ActionClient waits DEATH_GRACE_S for them before it fails a goal as died.
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._declared.clear()
        if self.session is not None:
            session, self.session = self.session, None
            await asyncio.to_thread(session.close)

    async def __aenter__(self) -> "Bus":
        return await self.open()

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()

    def undeclare(self, entity: Any) -> None:
        """Undeclare one entity this bus declared (a queryable, a liveliness subscriber, ...)."""
        if entity is None:
            return
        try:
            entity.undeclare()
        except Exception:
            pass
        try:
            self._declared.remove(entity)
        except ValueError:
            pass

    def resources(self) -> dict[str, int]:
        """What this bus holds now: subscriptions, declared entities, tasks (leak tests)."""
        return {"subscriptions": len(self._subs), "declared": len(self._declared), "tasks": len(self._tasks)}

    # -- typed specs (schemas.specs) -----------------------------------------------------------
    async def ask(self, spec: Any, request: Message | None, timeout: float = 5.0, *extra: str) -> Any:
        """Query a `schemas.specs.QuerySpec`: its key, its reply type."""
        return await self.query(spec.key(self.keys, *extra), request, spec.Reply, timeout=timeout)

    def answer(self, spec: Any, handler: Callable[[Any], Any], *extra: str, max_in_flight: int | None = None,
               max_request_bytes: int | None = None) -> Any:
        """Serve a `schemas.specs.QuerySpec` with ``handler(request) -> reply`` (admission: `serve`)."""
        return self.serve(spec.key(self.keys, *extra), spec.Request, spec.Reply, handler,
                          max_in_flight=max_in_flight, max_request_bytes=max_request_bytes)

    # -- the thread -> loop hand-over ----------------------------------------------------------
    def _hand_over(self, fn: Callable[..., Any], *args: Any) -> None:
        loop = self.loop
        if loop is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # loop closed between the check and the call
            pass

    def _count_handler_error(self, key: str, exc: BaseException) -> None:
        """A handler raised: counted (the heartbeat's ``errors``), logged with its traceback at
        most once per key per interval, never fatal."""
        self.counters.handler_errors += 1
        self.counters.last_error = f"handler for {key}: {exc!r}"[:300]
        now = time.monotonic()
        if now - self._handler_log_at.get(key, -1e9) >= DECODE_LOG_INTERVAL_S:
            self._handler_log_at[key] = now
            log.error("handler for %s failed (%d handler errors so far; not fatal): %r", key,
                      self.counters.handler_errors, exc, exc_info=exc)

    def _count_decode_error(self, key: str, exc: DecodeError) -> None:
        self.counters.decode_errors += 1
        self.counters.decode_errors_by_key[key] += 1
        now = time.monotonic()
        if now - self._decode_log_at.get(key, -1e9) >= DECODE_LOG_INTERVAL_S:
            self._decode_log_at[key] = now
            n = self.counters.decode_errors_by_key[key]
            log.warning("dropped bad payload (%d so far on this key): %s", n, exc)

    def _spawn(self, coro: Awaitable[Any]) -> asyncio.Task:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    # -- pub/sub --------------------------------------------------------------------------------
    def publisher(self, key: str, model: type[M], *, block: bool = False, lane: Lane = "data") -> Publisher[M]:  # noqa: D417
        """A typed publisher. ``block=True`` for events someone waits for (a status, a click, a
        result): Zenoh's congestion control BLOCK instead of DROP, so a saturated link delays
        them instead of losing them silently (issue 14: 0.8-6 % of click statuses lost at
        3,300 clicks/s). Sensor streams keep DROP: the next sample supersedes a lost one.
        ``lane``: the stream's Zenoh priority (`LANES`): "control" for the clock, hardware states
        and commands, "bulk" for images, "safety" for stops; "data" (default) for the rest."""
        self._check_io("out", key)
        _check_key(key)
        pub = Publisher(self, key, model, block=block, lane=lane)
        self._declared.append(pub._pub)
        return pub

    def publish(self, key: str, msg: Message, *, lane: Lane = "data") -> None:
        """One-off put (for a stream, declare a `publisher`); ``lane`` as for `publisher`."""
        self._check_io("out", key)
        _check_key(key)
        if self.closing or self.session is None:  # as Publisher.put_bytes: dropped and counted, not raised
            self.counters.closed_out += 1
            return
        payload = encode(msg)
        if len(payload) >= BIG_PAYLOAD_BYTES:
            self._put_big(key, payload, type(msg).zenoh_encoding())
            return
        # one-off puts are events (commands, results, statuses): BLOCK, never dropped silently
        self.session.put(key, payload, encoding=zenoh.Encoding(type(msg).zenoh_encoding()),
                         congestion_control=zenoh.CongestionControl.BLOCK, priority=LANES[lane])
        self.counters.msgs_out += 1

    def _put_big(self, key: str, payload: bytes, encoding: str | None) -> None:
        """A big payload: refused beyond the codec's bound; else put with congestion control
        BLOCK (waits for the link's queue instead of dropping it)."""
        if len(payload) > MAX_PAYLOAD_BYTES:
            self.counters.refused_out += 1
            raise PayloadTooLarge(f"{key}: a {len(payload) / 1e6:.1f} MB message exceeds the {MAX_PAYLOAD_BYTES / 1e6:.0f} MB "
                                  "bound every decoder enforces; send less (or a reference to it)")
        kwargs: dict[str, Any] = {"congestion_control": zenoh.CongestionControl.BLOCK, "priority": LANES["bulk"]}
        if encoding is not None:
            kwargs["encoding"] = zenoh.Encoding(encoding)
        self.session.put(key, payload, **kwargs)
        self.counters.msgs_out += 1
        self.counters.big_out += 1

    def publish_bytes(self, key: str, payload: bytes, encoding: str | None = None) -> None:
        """Put raw bytes: for benchmarks and bad-payload tests only."""
        _check_key(key)
        if len(payload) >= BIG_PAYLOAD_BYTES:
            self._put_big(key, payload, encoding)
            return
        if encoding is None:
            self.session.put(key, payload)
        else:
            self.session.put(key, payload, encoding=zenoh.Encoding(encoding))
        self.counters.msgs_out += 1

    def subscribe(
        self,
        key: str,
        model: type[M],
        policy: QueuePolicy | None = None,
        callback: Callable[[M], Any] | None = None,
        *,
        max_age_s: float | None = None,
    ) -> Subscription[M]:
        """Typed subscription with a declared queue policy (default `Latest`).

        ``max_age_s``: the input's staleness bound in robot time (`Subscription.fresh`); a
        service's heartbeat lists the bounded inputs that are stale.

        ``callback``: a plain function is called on the loop thread for every message in order;
        a coroutine function runs in a consumer task, one message at a time (with `Latest`, the
        newest when it is free). Exceptions in callbacks are logged and counted, never fatal.
        """
        self._check_io("in", key)
        sub: Subscription[M] = Subscription(self, key, model, policy or Latest(), max_age_s)
        if callback is not None:
            if inspect.iscoroutinefunction(callback):
                sub._task = self._spawn(self._consume(sub, callback))
            else:
                sub._sync_cb = callback

        def on_sample(sample: Any) -> None:  # Zenoh thread: copy out and hand over, nothing else
            try:
                data = sample.payload.to_bytes()
                enc = str(sample.encoding)
                k = str(sample.key_expr)
            except Exception:
                return
            sub._offer(k, enc, data)

        sub._zsub = self.session.declare_subscriber(key, zenoh.handlers.Callback(on_sample, indirect=False))
        self._subs.add(sub)
        return sub

    async def _consume(self, sub: Subscription[M], callback: Callable[[M], Awaitable[Any]]) -> None:
        while not sub._closed:
            msg = await sub.get()
            try:
                await callback(msg)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._count_handler_error(sub.key, exc)

    # -- queries --------------------------------------------------------------------------------
    async def query(
        self,
        key: str,
        request: Message | None,
        response_model: type[P],
        timeout: float = 5.0,
    ) -> P:
        """Ask the queryable on ``key``; the first good reply wins. `ErrorReply` -> `QueryError`."""
        t0 = time.monotonic()
        replies = await self._get(key, request, timeout)
        if not replies:
            hint = "is the service running?"
            if self.options.credentials is not None:  # the secure stack's router drops what an identity may not ask
                hint = f"is the service running, and may identity {self.options.credentials.identity!r} call it?"
            waited_s = time.monotonic() - t0
            if waited_s < 0.5 * timeout:  # the query ended with no answer: nothing serves the key (any more)
                raise QueryTimeout(key, f"nothing answered (after {waited_s:.2f} s; {hint})")
            raise QueryTimeout(key, f"no reply within {timeout:.1f} s ({hint})")
        last_error = "no valid reply"
        for rkey, enc, data, is_err in replies:
            if is_err or enc.endswith(";" + ErrorReply.schema_id()):
                try:
                    err = decode(ErrorReply, data, key=rkey)
                    last_error = err.reason
                except DecodeError:
                    last_error = data.decode("utf-8", "replace")[:200] or "error reply"
                continue
            try:
                return decode(response_model, data, key=rkey, encoding=enc)  # type: ignore[return-value]
            except DecodeError as exc:
                self._count_decode_error(rkey, exc)
                last_error = str(exc)
        raise QueryError(key, last_error)

    async def _collect(self, start: Callable[[Any], Any], extract: Callable[[Any], Any], timeout: float) -> list[Any]:
        """Run a Zenoh get (``start(callback_handler)``) and gather ``extract(reply)`` of every
        reply on the loop; returns when Zenoh says all replies are in, or after ``timeout``."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future = loop.create_future()
        items: list[Any] = []

        def on_reply(reply: Any) -> None:  # Zenoh thread
            try:
                item = extract(reply)
            except Exception:
                return
            if item is not None:
                self._hand_over(items.append, item)

        def on_done() -> None:  # Zenoh thread: all replies in (or timeout)
            self._hand_over(lambda: done.done() or done.set_result(None))

        start(zenoh.handlers.Callback(on_reply, on_done, indirect=False))
        try:
            await within(asyncio.shield(done), timeout + 1.0)
        except asyncio.TimeoutError:
            pass
        # replies handed over before on_done are already queued ahead of it on the loop
        return items

    async def _get(self, key: str, request: Message | None, timeout: float) -> list[tuple[str, str, bytes, bool]]:
        def extract(reply: Any) -> tuple[str, str, bytes, bool]:
            if reply.ok is not None:
                s = reply.ok
                return (str(s.key_expr), str(s.encoding), s.payload.to_bytes(), False)
            e = reply.err
            return (key, str(e.encoding), e.payload.to_bytes(), True)

        self._check_io("calls", key)
        _check_key(key)
        kwargs: dict[str, Any] = {"timeout": timeout}
        if request is not None:
            kwargs["payload"] = encode(request)
            kwargs["encoding"] = zenoh.Encoding(type(request).zenoh_encoding())
        self.counters.msgs_out += 1
        replies = await self._collect(lambda handler: self.session.get(key, handler, **kwargs), extract, timeout)
        self.counters.msgs_in += len(replies)
        return replies

    def serve(
        self,
        key: str,
        request_model: type[Q],
        response_model: type[P],
        handler: Callable[[Q], Awaitable[P] | P],
        *,
        max_in_flight: int | None = None,
        max_request_bytes: int | None = None,
    ) -> Any:
        """Answer queries on ``key``. The handler gets the decoded request and returns the reply;
        a bad request, a `RequestError` or any exception is answered with an `ErrorReply`.

        Admission (before decoding): beyond ``max_in_flight`` requests being handled on this key,
        or a request over ``max_request_bytes``, the query is refused at once with the reason
        (counted: ``counters.refused_queries``) — never queued without bound."""

        self._check_io("serves", key)
        admission = _Admission(key, max_in_flight, max_request_bytes)

        def on_query(query: Any) -> None:  # Zenoh thread
            try:
                payload = query.payload
                data = payload.to_bytes() if payload is not None else b""
                enc = str(query.encoding) if query.encoding is not None else ""
            except Exception:
                data, enc = b"", ""
            self._hand_over(lambda: self._admit(admission, query, key, data, enc, request_model, handler))

        qable = self.session.declare_queryable(key, zenoh.handlers.Callback(on_query, indirect=False))
        self._declared.append(qable)
        return qable

    def _admit(self, adm: "_Admission", query: Any, key: str, data: bytes, enc: str, request_model: Any, handler: Any) -> None:
        reason = adm.refusal(len(data))
        if reason is not None:
            self.counters.msgs_in += 1
            self.counters.refused_queries += 1
            self._reply(query, key, ErrorReply(reason=reason, request_schema=request_model.schema_id()))
            try:
                query.drop()
            except Exception:
                pass
            return
        adm.in_flight += 1

        async def run() -> None:
            try:
                await self._answer(query, key, data, enc, request_model, handler)
            finally:
                adm.in_flight -= 1

        self._spawn(run())

    async def _answer(self, query: Any, key: str, data: bytes, enc: str, request_model: type[Q], handler: Any) -> None:
        self.counters.msgs_in += 1
        try:
            try:
                request = decode(request_model, data if data else b"\x80", key=key, encoding=enc or None)
            except DecodeError as exc:
                self._count_decode_error(key, exc)
                self._reply(query, key, ErrorReply(reason=exc.reason, request_schema=request_model.schema_id()))
                return
            try:
                result = handler(request)
                if inspect.isawaitable(result):
                    result = await result
            except RequestError as exc:
                self._reply(query, key, ErrorReply(reason=str(exc), request_schema=request_model.schema_id()))
                return
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                self._count_handler_error(key, exc)
                self._reply(query, key, ErrorReply(reason=f"internal error: {exc!r}"[:500]))
                return
            self._reply(query, key, result)
        finally:
            try:
                query.drop()
            except Exception:
                pass

    def _reply(self, query: Any, key: str, msg: Message) -> None:
        try:
            query.reply(query.key_expr, encode(msg), encoding=zenoh.Encoding(type(msg).zenoh_encoding()))
            self.counters.msgs_out += 1
        except Exception:
            log.exception("cannot reply on %s", key)

    # -- liveliness -------------------------------------------------------------------------------
    def declare_token(self, key: str) -> Any:
        token = self.session.liveliness().declare_token(key)
        self._declared.append(token)
        return token

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], Any]) -> Any:
        """Call ``on_change(key, alive)`` on the loop for every token appearing or vanishing
        (tokens already alive are reported at once)."""

        def on_sample(sample: Any) -> None:  # Zenoh thread
            try:
                alive = sample.kind == zenoh.SampleKind.PUT
                k = str(sample.key_expr)
            except Exception:
                return
            self._hand_over(on_change, k, alive)

        sub = self.session.liveliness().declare_subscriber(
            key_expr, zenoh.handlers.Callback(on_sample, indirect=False), history=True
        )
        self._declared.append(sub)
        return sub

    async def alive(self, key_expr: str, timeout: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens alive now under ``key_expr``."""
        keys = await self._collect(
            lambda handler: self.session.liveliness().get(key_expr, handler, timeout=timeout),
            lambda reply: str(reply.ok.key_expr) if reply.ok is not None else None,
            timeout,
        )
        return sorted(set(keys))

    async def wait_alive(self, key: str, timeout: float) -> bool:
        """Wait until the liveliness token ``key`` exists."""
        event = asyncio.Event()

        def on_change(k: str, alive: bool) -> None:
            if alive:
                event.set()

        sub = self.watch_liveliness(key, on_change)
        try:
            await within(event.wait(), timeout)
            return True
        except asyncio.TimeoutError:
            return False
        finally:
            self.undeclare(sub)
