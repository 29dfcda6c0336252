"""Every service sees the estop: `EStopWatch` follows ``hw/estop/state`` and refuses motion with
its reason.

    self.estop = EStopWatch(self.bus)
    self.estop.refuse_if_engaged("scan")        # raises EStopEngaged("scan refused: estop engaged: ...")
    result = await self.estop.guard(do_scan())    # cancelled, EStopEngaged, the moment it engages

The latch itself is the hardware driver's (the sim): engaged on ``hw/estop`` by anyone, released
only on ``hw/estop/release`` (docs/architecture.md, "Reliability").
"""

from __future__ import annotations

import asyncio
from typing import Any, Awaitable, TypeVar

from schemas.hw import EStopState

from services.common.bus import Latest

T = TypeVar("T")


class EStopEngaged(RuntimeError):
    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class EStopWatch:
    def __init__(self, bus: Any):
        self.engaged = False
        self.reason = ""
        self._engaged_event = asyncio.Event()
        self.sub = bus.subscribe(bus.keys.estop_state, EStopState, Latest(), self._on_state)

    def _on_state(self, st: EStopState) -> None:
        self.engaged = bool(st.engaged)
        self.reason = st.reason
        if self.engaged:
            self._engaged_event.set()
        else:
            self._engaged_event.clear()

    def why(self) -> str:
        return f"estop engaged: {self.reason or 'no reason given'}"

    def refuse_if_engaged(self, what: str) -> None:
        if self.engaged:
            raise EStopEngaged(f"{what} refused: {self.why()}")

    async def guard(self, aw: Awaitable[T], what: str = "motion") -> T:
        """``await aw`` unless the estop engages first: then ``aw`` is cancelled and
        `EStopEngaged` raised with the estop's reason."""
        task = asyncio.ensure_future(aw)
        stop = asyncio.ensure_future(self._engaged_event.wait())
        try:
            await asyncio.wait({task, stop}, return_when=asyncio.FIRST_COMPLETED)
            if task.done():
                return task.result()
            raise EStopEngaged(f"{what} stopped: {self.why()}")
        finally:
            stop.cancel()
            if not task.done():
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
