"""A small real service for the runtime's contract tests: ``python -m tests.helpers.echo_service``.

- subscribes ``<ns>/echo/in`` (`Click`, FIFO) and republishes each click on ``<ns>/echo/out``;
- serves the query ``<ns>/echo/query/stamp`` (`Empty` -> `Clock`: its clock's now());
- serves the action ``<ns>/echo/action/count`` (goal `CountGoal`, feedback `CountFeedback`,
  result `CountResult`) counting up to ``goal.n``, one step per ``goal.step_s`` of robot time.
"""

from __future__ import annotations

import sys

from pydantic import BaseModel, Field

from schemas.click import Click
from schemas.common import Empty
from schemas.sim import Clock
from services.common.actions import ActionFailed, ActionServer, GoalContext
from services.common.bus import Fifo
from services.common.service import Service, run_service


class CountGoal(BaseModel):
    n: int = Field(ge=0)
    step_s: float = Field(0.01, gt=0)
    fail_at: int | None = None


class CountFeedback(BaseModel):
    i: int


class CountResult(BaseModel):
    total: int


class EchoConfig(BaseModel):
    queue_size: int = Field(64, gt=0)


class EchoService(Service):
    """Echo clicks, tell the time, count: the runtime's test service."""

    name = "echo"
    Config = EchoConfig

    async def setup(self) -> None:
        out = self.bus.publisher(self.keys.service("echo", "out"), Click)
        self.bus.subscribe(self.keys.service("echo", "in"), Click, Fifo(self.config.queue_size), out.put)
        self.bus.serve(self.keys.query("echo", "stamp"), Empty, Clock, lambda _r: Clock(sim_time_s=max(0.0, self.now())))
        self.counter = ActionServer(self.bus, "echo", "count", CountGoal, CountFeedback, CountResult, self.count, now=self.now)

    async def count(self, goal: CountGoal, ctx: GoalContext[CountFeedback]) -> CountResult:
        for i in range(goal.n):
            if goal.fail_at is not None and i == goal.fail_at:
                raise ActionFailed(f"asked to fail at {i}")
            ctx.feedback(CountFeedback(i=i))
            await self.clock.sleep(goal.step_s)
        return CountResult(total=goal.n)


if __name__ == "__main__":
    sys.exit(run_service(EchoService))
