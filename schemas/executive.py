"""The executive's messages (issue 12): the robot's state as the user meets it, stop requests, the
outcome of every behaviour, and the executive's answer to a click.

| key | direction | message |
|---|---|---|
| ``<ns>/interface/click`` | in | `Click` (accepted clicks, from the interface) |
| ``<ns>/executive/stop`` | in | `StopRequest`: cancel the running behaviour (``elle stop``) |
| ``<ns>/executive/state`` | out | `ExecutiveState`, at 2 Hz and on every change |
| ``<ns>/executive/outcome`` | out | `BehaviourOutcome`, when a behaviour ends |
| ``<ns>/executive/click/status`` | out | `ClickStatus` (schemas.click): taken, or refused with the reason |
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Struct, Vec3

RobotState = Literal["Free_To_Grasp", "Object_In_Gripper", "unknown"]
"""003 sec III: what the gripper holds, from manipulation's gripper status (never from truth)."""

BehaviourName = Literal[
    "Grasp_On_Floor", "Grasp_On_Table", "Follow_Laserpoint", "Reachout_And_Touch", "Deliver_To_Person",
    "Deliver_To_Table", "",
]

Mode = Literal["starting", "waiting", "busy", "stopping", "estop", "fault"]
"""waiting: ready for a click; busy: a behaviour runs; stopping: it is being stopped; estop: the
emergency stop is latched; fault: a service the robot needs is missing (motion stopped)."""


class StepRecord(Struct):
    """One step of a behaviour's timeline (robot time)."""

    name: str
    started_s: Finite
    ended_s: Finite | None = None
    outcome: str = ""
    detail: str = ""


class ExecutiveState(Message):
    """Published at ``state_hz`` and on every change."""

    header: Header = Header()
    robot_state: RobotState = "unknown"
    mode: Mode = "starting"
    behaviour: BehaviourName = ""
    step: str = ""
    progress: Finite = Field(0.0, ge=0.0, le=1.0)
    click_id: str = ""
    text: str = Field("", description="what the robot is doing or waiting for, for a person")
    last_outcome: Literal["succeeded", "failed", "refused", "cancelled", ""] = ""
    last_reason: str = Field("", description="why the last behaviour or click ended as it did, for a person")
    faults: list[str] = Field(default_factory=list, description="what the safety monitors see now")
    waiting_for_click: bool = Field(False, description="the robot asked the user for a (second) click")
    behaviours_run: int = 0


class StopRequest(Message):
    """Cancel the running behaviour (``elle stop``, an explicit stop click)."""

    header: Header = Header()
    reason: str = Field("stop requested", max_length=200)


class BehaviourOutcome(Message):
    """A behaviour ended: how, why (for a person), and its timeline."""

    header: Header = Header()
    click_id: str   # the click that started the behaviour (its status said accepted), also after a second click
    behaviour: BehaviourName
    outcome: Literal["succeeded", "failed", "refused", "cancelled"]
    reason: str = ""
    click_m: Vec3 = (0.0, 0.0, 0.0)
    steps: list[StepRecord] = Field(default_factory=list)
    robot_state_after: RobotState = "unknown"
    duration_s: Finite = 0.0
