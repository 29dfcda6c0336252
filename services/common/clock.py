"""The robot clock: follows ``<ns>/sim/clock`` once one is published, wall time until then.

Nothing in a service calls ``time.time()`` or ``asyncio.sleep`` for robot timing: it calls
``clock.now()`` and ``await clock.sleep(dt)``, so the whole stack runs faster than real time in
the sim and at wall time on hardware. Once a sim clock has been seen the clock keeps following
it (a paused sim pauses time), so time never jumps back.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from typing import TYPE_CHECKING

from schemas.sim import Clock as ClockMsg

if TYPE_CHECKING:
    from services.common.bus import Bus


class Clock:
    def __init__(self, bus: "Bus | None" = None, *, follow_sim: bool = True):
        self._sim_time: float | None = None
        self.real_time_factor = 1.0
        self._sim_seen = asyncio.Event() if bus is not None else None
        self._waiters: list[tuple[float, int, asyncio.Future]] = []
        self._counter = itertools.count()
        self.sub = None
        if bus is not None and follow_sim:
            self.sub = bus.subscribe(bus.keys.sim_clock, ClockMsg, callback=self._on_clock)

    @property
    def following_sim(self) -> bool:
        return self._sim_time is not None

    def now(self) -> float:
        """Seconds: sim time when following the sim, else wall time (time.time())."""
        return self._sim_time if self._sim_time is not None else time.time()

    def _on_clock(self, msg: ClockMsg) -> None:
        t = float(msg.sim_time_s)
        if self._sim_time is not None and t < self._sim_time:
            # the sim was reset: wake every sleeper rather than strand it
            t_wake = float("inf")
        else:
            t_wake = t
        self._sim_time = t
        self.real_time_factor = float(msg.real_time_factor)
        if self._sim_seen is not None and not self._sim_seen.is_set():
            self._sim_seen.set()
        while self._waiters and self._waiters[0][0] <= t_wake:
            _, _, fut = heapq.heappop(self._waiters)
            if not fut.done():
                fut.set_result(None)

    async def sleep(self, dt_s: float) -> None:
        """Sleep ``dt_s`` seconds of robot time."""
        if dt_s <= 0:
            await asyncio.sleep(0)
            return
        if self._sim_time is None:
            if self._sim_seen is None:
                await asyncio.sleep(dt_s)
                return
            t0 = time.monotonic()
            try:
                await asyncio.wait_for(self._sim_seen.wait(), dt_s)
            except asyncio.TimeoutError:
                return
            dt_s -= time.monotonic() - t0  # the sim started meanwhile: the rest in sim time
            if dt_s <= 0:
                return
        await self.sleep_until(self.now() + dt_s)

    async def sleep_until(self, t_s: float) -> None:
        """Sleep until robot time ``t_s``."""
        if self._sim_time is None:
            await self.sleep(t_s - time.time())
            return
        if self._sim_time >= t_s:
            await asyncio.sleep(0)
            return
        fut = asyncio.get_running_loop().create_future()
        heapq.heappush(self._waiters, (t_s, next(self._counter), fut))
        await fut
