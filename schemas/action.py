"""Action envelopes: goal -> feedback* -> result, with cancel, a timeout and an id.

An action ``<name>`` served by ``<service>`` lives under ``<ns>/<service>/action/<name>/``:

| key | kind | payload |
|---|---|---|
| ``goal`` | queryable | `GoalRequest[G]` -> `GoalResponse` (accepted or the reason not) |
| ``cancel`` | queryable | `CancelRequest` -> `GoalResponse` |
| ``get_result`` | queryable | `ResultRequest` -> `Result[R]` (kept for the last goals; ``executing`` while running) |
| ``feedback/<goal_id>`` | publication | `Feedback[F]` |
| ``result/<goal_id>`` | publication | `Result[R]` |
| ``status`` | publication | `ActionStatus` on every state change (for observers) |

The client subscribes to feedback and result before it sends the goal, fails the goal at once when
the server's liveliness token disappears, fetches the result with ``get_result`` when the status
says the goal ended and no result came, and cancels and fails it when its timeout expires. The
timeout is robot time (``services.common.clock``).
"""

from __future__ import annotations

from typing import Annotated, Generic, Literal, TypeVar

from pydantic import BaseModel, Field

from schemas.codec import Message
from schemas.common import Finite, Header

GoalId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
"""A goal id becomes a key segment (``feedback/<goal_id>``): short, and no ``/ * $ ? #``. A 100 kB id
from the wire made a key no Zenoh batch can hold; with congestion control BLOCK that panicked
zenoh-python and killed the service (found by `elle bench fuzz`)."""

G = TypeVar("G", bound=BaseModel)
F = TypeVar("F", bound=BaseModel)
R = TypeVar("R", bound=BaseModel)

GoalState = Literal["accepted", "executing", "succeeded", "failed", "canceled", "timed_out", "rejected"]
TERMINAL_STATES = ("succeeded", "failed", "canceled", "timed_out", "rejected")


class GoalRequest(Message, Generic[G]):
    header: Header = Header()
    goal_id: GoalId
    timeout_s: Finite = Field(60.0, gt=0.0, le=86400.0)
    goal: G


class GoalResponse(Message):
    goal_id: str
    accepted: bool
    reason: str = ""


class CancelRequest(Message):
    goal_id: GoalId


class ResultRequest(Message):
    """Ask an action server for a goal's result (``<action>/get_result``), in case the result
    publication was lost; a running goal answers with state ``executing``."""

    goal_id: GoalId


class Feedback(Message, Generic[F]):
    header: Header = Header()
    goal_id: str
    feedback: F


class Result(Message, Generic[R]):
    """The end of a goal. ``result`` is present when ``state == "succeeded"`` (and may be when
    it failed with partial data); ``reason`` says why otherwise."""

    header: Header = Header()
    goal_id: str
    state: GoalState
    reason: str = ""
    result: R | None = None


class ActionStatus(Message):
    header: Header = Header()
    action: str
    goal_id: str
    state: GoalState
    reason: str = ""
