"""One owner per actuator: leases granted by the hardware driver, held and renewed by services.

The rule (docs/architecture.md, "Who owns what"): a command to an actuator (``hw/<actuator>/cmd``,
``hw/base/cmd_vel``) is applied only when it carries the ``lease_id`` of the actuator's current
lease. A service asks the driver for a lease on ``hw/lease`` (`LeaseRequest`), gets it when the
actuator is free (or its own), and keeps it by renewing it within ``ttl_s`` of robot time. A
second service asking while the lease is held gets a refusal that names the holder. A lease
lapses when its holder's liveliness token (``<ns>/live/<holder>``) vanishes — the process died:
at once — or when it is not renewed within ``ttl_s`` (a hung holder). The driver then holds the
actuator where it is (the base stops), so a dead owner never leaves a motor running.

The TTL is counted in robot time *and* in wall time: a lease lapses only once both have passed
since its last renewal. Expiry detects a hung *process*, which is a wall-clock matter (like the
supervisor's heartbeat bound); at ``speed = "max"`` the sim runs 20x faster than the wall, and a
robot-time TTL alone made renewals from a busy process (the 2-core machine under load) arrive
"late" and lapse a lease its holder was still using. On hardware both clocks agree.

A *frozen* holder (SIGSTOPped, or its machine stalled) is caught sooner than its TTL: while a
process holds a lease, a thread of its own (not its event loop: a busy loop does not silence it,
a stopped process does) puts `LeaseAlive` on ``<ns>/<holder>/lease_alive`` every
``LEASE_ALIVE_PERIOD_S`` of wall time. The driver pauses the motion of the position actuators
(zenither, tilt, arm, pan/tilt) of a holder it has heard from but not for its
``lease_alive_timeout_s``, where they are, and lets them go on to their targets when it hears the
holder again; the TTL still ends the lease of a holder whose loop hangs (issue 14 item 3: a
SIGSTOPped perception's carriage ran on until its 2 s TTL).

`LeaseTable` is the driver's side (pure, robot time passed in); `Lease` is the service's side
(``async with Lease(bus, clock, "perception", ["zenither", "tilt"]) as lease: ... lease.id``).
"""

from __future__ import annotations

import asyncio
import atexit
import logging
import os
import threading
import uuid
import weakref
from dataclasses import dataclass
from typing import Callable, Iterable

from schemas.hw import ACTUATORS, LeaseAlive, LeaseReply, LeaseRequest
from schemas.specs import HW_LEASE

log = logging.getLogger("elle.lease")

HW_DRIVER = os.environ.get("ELLE_HW_DRIVER", "sim")
"""The service that grants leases (the hardware driver; the sim in simulation). A lease ends at
once, with a reason, when the driver's liveliness token vanishes (it died or restarts: its lease
table, and so every lease, is gone), so in-flight actions fail promptly instead of timing out."""


LEASE_ALIVE_PERIOD_S = 0.02
"""Wall seconds between two `LeaseAlive` beats of a holder (50 Hz)."""


_BEATS: "weakref.WeakSet[_AliveBeat]" = weakref.WeakSet()


@atexit.register
def _stop_beats() -> None:
    """No beat thread inside a put while the interpreter finalises."""
    beats = list(_BEATS)
    for b in beats:
        b.stop()
    for b in beats:
        b._thread.join(0.5)


class _AliveBeat:
    """The thread that puts a holder's `LeaseAlive` beats while any of its leases on one bus is
    held (one per bus and holder, for the bus's lifetime; idle while no lease is held)."""

    def __init__(self, bus, holder: str):
        self.holder = holder
        self.pub = bus.publisher(bus.keys.lease_alive(holder), LeaseAlive, lane="control")
        self.users = 0
        self.beats = 0
        self._wake = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._main, name=f"lease-alive-{holder}", daemon=True)
        self._thread.start()
        _BEATS.add(self)

    @classmethod
    def of(cls, bus, holder: str) -> "_AliveBeat | None":
        """The holder's beat on ``bus`` (None for a bus that cannot publish: a test double)."""
        if not hasattr(bus, "publisher"):
            return None
        beats = bus.__dict__.setdefault("_lease_alive_beats", {})
        beat = beats.get(holder)
        if beat is None or not beat._thread.is_alive():
            beat = beats[holder] = cls(bus, holder)
        return beat

    def hold(self) -> None:
        self.users += 1
        self._wake.set()

    def let_go(self) -> None:
        self.users = max(0, self.users - 1)

    def stop(self) -> None:
        self._closed = True
        self._wake.set()

    def _main(self) -> None:
        while not self._closed:
            if self.users <= 0:
                self._wake.wait()
                self._wake.clear()
                continue
            try:
                self.pub.put(LeaseAlive(holder=self.holder, seq=self.beats))
            except Exception as exc:  # the bus closed under us: nothing more to say
                log.debug("lease-alive beat of %s stopped: %s", self.holder, exc)
                return
            self.beats += 1
            self._wake.wait(LEASE_ALIVE_PERIOD_S)
            self._wake.clear()


class LeaseRefused(RuntimeError):
    """The actuator is someone else's (``reason`` names the holder), or the driver did not answer."""

    def __init__(self, actuator: str, reason: str):
        self.actuator, self.reason = actuator, reason
        super().__init__(reason)


class LeaseLost(RuntimeError):
    """The lease ended while something needed it (``reason``: why, for a person)."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


# -- the driver's side -------------------------------------------------------------------------------
@dataclass
class Held:
    holder: str
    lease_id: str
    expires_s: float  # robot time
    ttl_s: float
    renewed_wall_s: float  # time.monotonic() of the grant or last renewal


class LeaseTable:
    """The leases of a driver's actuators. Pure: every call takes the robot time ``now_s``."""

    def __init__(self, actuators: Iterable[str] = ACTUATORS):
        self.actuators = tuple(actuators)
        self.held: dict[str, Held] = {}
        self.refused_commands: dict[str, int] = {a: 0 for a in self.actuators}

    @staticmethod
    def _lapsed(h: Held, now_s: float, wall_s: float | None) -> bool:
        robot_over = h.expires_s < now_s
        wall_over = wall_s is None or wall_s - h.renewed_wall_s > h.ttl_s
        return robot_over and wall_over

    def _live(self, actuator: str, now_s: float, wall_s: float | None = None) -> Held | None:
        h = self.held.get(actuator)
        return h if h is not None and not self._lapsed(h, now_s, wall_s) else None

    def request(self, req: LeaseRequest, now_s: float, wall_s: float | None = None) -> LeaseReply:
        a = req.actuator
        if a not in self.actuators:
            return LeaseReply(actuator=a, granted=False, reason=f"this driver has no actuator {a!r}")
        if not req.holder.strip():
            return LeaseReply(actuator=a, granted=False, reason="a lease needs a holder name (the service asking)")
        cur = self._live(a, now_s, wall_s)
        if req.op == "acquire":
            if cur is not None and cur.holder != req.holder:
                return LeaseReply(actuator=a, granted=False, holder=cur.holder, expires_s=cur.expires_s,
                                  reason=f"{a} is in use by {cur.holder} (lease until t={cur.expires_s:.2f} s unless renewed)")
            held = Held(req.holder, uuid.uuid4().hex[:16], now_s + req.ttl_s, req.ttl_s, wall_s if wall_s is not None else 0.0)
            self.held[a] = held
            return LeaseReply(actuator=a, granted=True, lease_id=held.lease_id, holder=held.holder, expires_s=held.expires_s)
        if cur is None or cur.lease_id != req.lease_id:
            who = f" (held by {cur.holder})" if cur is not None else ""
            verb = "renew" if req.op == "renew" else "release"
            return LeaseReply(actuator=a, granted=False, holder=cur.holder if cur else "",
                              reason=f"cannot {verb} {a}: lease {req.lease_id or '-'} is not the current one{who}")
        if req.op == "renew":
            cur.expires_s = now_s + req.ttl_s
            cur.ttl_s = req.ttl_s
            cur.renewed_wall_s = wall_s if wall_s is not None else cur.renewed_wall_s
            return LeaseReply(actuator=a, granted=True, lease_id=cur.lease_id, holder=cur.holder, expires_s=cur.expires_s)
        del self.held[a]
        return LeaseReply(actuator=a, granted=True, lease_id=req.lease_id, holder=cur.holder, reason="released")

    def check(self, actuator: str, lease_id: str, now_s: float, wall_s: float | None = None) -> str | None:
        """None if a command with ``lease_id`` may drive ``actuator`` now, else the reason (the
        refusal is counted)."""
        cur = self._live(actuator, now_s, wall_s)
        if cur is not None and cur.lease_id == lease_id and lease_id:
            return None
        self.refused_commands[actuator] = self.refused_commands.get(actuator, 0) + 1
        if cur is None:
            return f"{actuator} command refused: no lease held (acquire one on hw/lease)"
        return f"{actuator} command refused: {actuator} is leased to {cur.holder}"

    def expire(self, now_s: float, wall_s: float | None = None) -> list[str]:
        """Drop the leases that lapsed; returns the actuators they were on."""
        gone = [a for a, h in self.held.items() if self._lapsed(h, now_s, wall_s)]
        for a in gone:
            log.warning("lease on %s held by %s lapsed (not renewed within %.2f s)", a, self.held[a].holder, self.held[a].ttl_s)
            del self.held[a]
        return gone

    def revoke_holder(self, holder: str) -> list[str]:
        """Drop every lease of ``holder`` (its process is gone); returns the actuators."""
        gone = [a for a, h in self.held.items() if h.holder == holder]
        for a in gone:
            log.warning("lease on %s revoked: its holder %s is gone", a, holder)
            del self.held[a]
        return gone

    def holder(self, actuator: str, now_s: float, wall_s: float | None = None) -> str:
        cur = self._live(actuator, now_s, wall_s)
        return cur.holder if cur else ""


# -- the service's side ------------------------------------------------------------------------------
class Lease:
    """Hold leases on some actuators while a block runs (acquired in a fixed order, renewed in
    the background every ``ttl_s / 4`` of robot time, released on the way out).

    ``lost`` is set (and ``on_lost`` called) if a renewal is refused: the commands are then
    refused by the driver anyway; whatever needed the actuator must stop.
    """

    def __init__(self, bus, clock, holder: str, actuators: Iterable[str], *, ttl_s: float = 2.0,
                 on_lost: Callable[[str, str], None] | None = None, query_timeout_s: float = 3.0,
                 driver: str | None = None, retake_lapsed: bool = False):
        self.bus, self.clock, self.holder = bus, clock, holder
        self.actuators = sorted(set(actuators), key=ACTUATORS.index)  # fixed order: no deadlock
        self.ttl_s = ttl_s
        self.ids: dict[str, str] = {}
        self.lost = asyncio.Event()
        self.lost_reason = ""
        self.on_lost = on_lost
        self.query_timeout_s = query_timeout_s
        self.driver = HW_DRIVER if driver is None else driver
        self._task: asyncio.Task | None = None
        self._driver_watch = None
        self._beat: _AliveBeat | None = None
        self.retake_lapsed = retake_lapsed
        self.retaken = 0

    @property
    def held(self) -> bool:
        """Acquired, and no renewal refused since."""
        return bool(self.ids) and not self.lost.is_set()

    def id(self, actuator: str) -> str:
        """The lease id to put on a command to ``actuator`` ("" when not held)."""
        return self.ids.get(actuator, "")

    async def _ask(self, actuator: str, op: str) -> LeaseReply:
        req = LeaseRequest(actuator=actuator, op=op, holder=self.holder, lease_id=self.ids.get(actuator, ""), ttl_s=self.ttl_s)
        try:
            return await self.bus.ask(HW_LEASE, req, timeout=self.query_timeout_s)
        except Exception as exc:  # QueryError: no driver, or it refused the request
            reason = getattr(exc, "reason", str(exc))
            who = f"the hardware driver {self.driver or 'on hw/lease'}"
            return LeaseReply(actuator=actuator, granted=False, reason=f"no lease for {actuator}: {who} did not answer ({reason})")

    async def acquire(self) -> "Lease":
        for a in self.actuators:
            rep = await self._ask(a, "acquire")
            if not rep.granted:
                await self.release()
                raise LeaseRefused(a, rep.reason)
            self.ids[a] = rep.lease_id
        self._task = asyncio.ensure_future(self._renew())
        self._beat = _AliveBeat.of(self.bus, self.holder)
        if self._beat is not None:
            self._beat.hold()
        if self.driver:
            self._driver_watch = self.bus.watch_liveliness(self.bus.keys.live(self.driver), self._on_driver)
        return self

    def _lose(self, actuator: str, reason: str) -> None:
        if self.lost.is_set():
            return
        self.lost_reason = reason
        self.lost.set()
        log.warning("lost the lease on %s: %s", actuator, reason)
        if self.on_lost is not None:
            self.on_lost(actuator, reason)

    def _on_driver(self, key: str, alive: bool) -> None:
        if not alive and self.ids:
            self._lose(next(iter(self.ids)), f"the hardware driver {self.driver} is gone (died or restarting): "
                       "its leases ended with it")

    async def guard(self, aw):
        """``await aw`` unless the lease is lost first: then ``aw`` is cancelled and `LeaseLost`
        raised with the reason (an action fails at once, not at its timeout)."""
        task = asyncio.ensure_future(aw)
        lost = asyncio.ensure_future(self.lost.wait())
        try:
            await asyncio.wait({task, lost}, return_when=asyncio.FIRST_COMPLETED)
            if task.done():
                return task.result()
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            raise LeaseLost(self.lost_reason)
        finally:
            lost.cancel()
            if not task.done():
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)

    async def _renew(self) -> None:
        """Every ``ttl_s / 4``, all the actuators' renewals at once: one after the other, a loaded
        machine's query round trips (~0.7 s each) added up past the TTL for three actuators, and
        the first lapsed while its holder was alive (a touch lost its zenither lease that way)."""
        while True:
            await self.clock.sleep(self.ttl_s / 4.0)
            held = list(self.ids)
            reps = await asyncio.gather(*(self._ask(a, "renew") for a in held))
            for a, rep in zip(held, reps):
                if not rep.granted and not await self._retake(a, rep):
                    self._lose(a, rep.reason)

    async def _retake(self, actuator: str, refused: LeaseReply) -> bool:
        """With ``retake_lapsed``: a renewal refused because the lease lapsed (this process was
        not scheduled for its TTL: the driver has already held the actuator, the base stopped)
        and nobody else holds the actuator is followed by an acquire under the same holder name;
        True if granted (``id()`` gives the new lease id). For a velocity stream (the base),
        whose next command says what to do now; not for a position target, which the driver's
        hold has replaced."""
        if not (self.retake_lapsed and not refused.holder and "did not answer" not in refused.reason
                and not self.lost.is_set()):
            return False
        rep = await self._ask(actuator, "acquire")
        if not rep.granted or self.lost.is_set():
            return False
        self.ids[actuator] = rep.lease_id
        self.retaken += 1
        log.warning("the lease on %s had lapsed (%s): taken back (%d so far)", actuator, refused.reason, self.retaken)
        return True

    async def release(self) -> None:
        if self._beat is not None:
            self._beat.let_go()
            self._beat = None
        if self._driver_watch is not None:
            self.bus.undeclare(self._driver_watch)
            self._driver_watch = None
        if self._task is not None:
            self._task.cancel()
            # bounded: a renewal in flight ends with its query (3 s at most)
            await asyncio.wait({self._task}, timeout=self.query_timeout_s + 1.0)
            self._task = None
        for a in list(self.ids):
            await self._ask(a, "release")
            self.ids.pop(a, None)

    async def __aenter__(self) -> "Lease":
        return await self.acquire()

    async def __aexit__(self, *exc) -> None:
        await asyncio.shield(self.release())
