"""Manipulation's messages (issue 11): the arm behaviours as actions, the gripper state, the
collision monitor's stops. All geometry in ``base`` unless the header says otherwise.

| key | direction | message |
|---|---|---|
| ``<ns>/manipulation/gripper`` | out | `GripperStatus`: holding / empty from the finger forces and aperture, at a steady rate and on change |
| ``<ns>/manipulation/monitor`` | out | `ArmMonitorEvent`: a collision stop (finger-force jump, force-plate deviation) |
| ``<ns>/manipulation/action/grasp/...`` | action | `GraspGoal` -> `ManipFeedback`* -> `GraspResult` |
| ``<ns>/manipulation/action/place/...`` | action | `PlaceGoal` -> `ManipFeedback`* -> `PlaceResult` |
| ``<ns>/manipulation/action/deliver/...`` | action | `DeliverGoal` -> `ManipFeedback`* -> `DeliverResult` |
| ``<ns>/manipulation/action/touch/...`` | action | `TouchGoal` -> `ManipFeedback`* -> `TouchResult` |
| ``<ns>/manipulation/action/stow/...`` | action | `StowGoal` -> `ManipFeedback`* -> `StowResult` |

This is the contract the executive builds on; fields may be added, not renamed or removed.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Vec3

ManipOutcome = Literal[
    "succeeded",     # the action's post-condition holds on the robot's own sensing
    "failed",        # the behaviour ran and its post-condition does not hold (e.g. nothing held)
    "refused",       # bad goal (NaN, outside the workspace, holding for a grasp, empty for a place)
    "collision",     # the collision monitor stopped the arm (001 sec 4.6.3)
    "cancelled",
    "stale_input",   # a sensor the motion needs went stale: the arm was stopped
    "timeout",
    "estop",         # the estop is latched
]


class GripperStatus(Message):
    """What the gripper holds, from the finger forces and the aperture (never from truth): the
    executive's Free_To_Grasp / Object_In_Gripper (003 sec III)."""

    header: Header = Header()
    state: Literal["holding", "empty", "unknown"] = "unknown"
    aperture_m: Finite = 0.0
    left_force_n: Finite = 0.0
    right_force_n: Finite = 0.0
    reason: str = ""
    busy: bool = Field(False, description="an arm action is running")
    action: str = ""
    arm_stowed: bool | None = Field(None, description="the arm is in its driving pose (manipulation's stow pose, from the "
                                    "arm's joint state); False after an action that was stopped part-way (estop, a "
                                    "restart); None: unknown (no fresh arm state)")


class ArmMonitorEvent(Message):
    """The collision monitor stopped the arm (001 sec 4.6.3): which check, and the readings."""

    header: Header = Header()
    kind: Literal["finger_force_jump", "forceplate_force", "forceplate_torque", "stale_input"]
    value: Finite = 0.0
    threshold: Finite = 0.0
    reason: str = ""


class ManipFeedback(Message):
    """An arm action's progress: its step (e.g. approach, descend, close, lift, check) and the
    readings that matter for it."""

    header: Header = Header()
    step: str
    text: str = ""
    left_force_n: Finite = 0.0
    right_force_n: Finite = 0.0
    aperture_m: Finite = 0.0
    carriage_m: Finite = 0.0


class _ManipResult(Message):
    header: Header = Header(frame="base")
    outcome: ManipOutcome
    reason: str = Field("", description="in words a user understands")
    step: str = Field("", description="the step that ended the action")
    left_force_n: Finite = 0.0
    right_force_n: Finite = 0.0
    aperture_m: Finite = 0.0
    holding: bool = False


class GraspGoal(Message):
    """Grasp at ``grasp_m`` (base) with the fingers at ``finger_yaw_rad`` (001 sec 4.4.1), on a
    surface at ``surface_height_m``; ``rule`` from perception's grasp feature (``raised_point``:
    an object wider than the gripper). ``method``: the 2009 overhead grasp (default) or the 2008
    eye-in-hand grasp (002 sec 4.4)."""

    header: Header = Header(frame="base")
    grasp_m: Vec3
    finger_yaw_rad: Finite = 0.0
    surface_height_m: Finite
    rule: Literal["centroid", "raised_point"] = "centroid"
    method: Literal["overhead_2009", "eye_in_hand_2008"] = "overhead_2009"
    object_height_m: Finite | None = Field(None, ge=0.0, le=1.0)
    object_centre_m: Vec3 | None = Field(None, description=(
        "the object's centre (base; perception's segmented target's centroid): a raised-point grasp holds the object "
        "off centre, and a later place puts the centre, not the grasp point, on its goal (place.centre_held_object)"))


class GraspResult(_ManipResult):
    """``grasped_m`` / ``finger_yaw_used_rad``: where the gripper went down (base) and its closing
    axis; for the eye-in-hand grasp (002 sec 4.4) the visual segmentation's refinement of the goal."""

    lifted_m: Finite = 0.0
    grasped_m: Vec3 | None = None
    finger_yaw_used_rad: Finite | None = None


class PlaceGoal(Message):
    """Place what the gripper holds at ``place_m`` (base; z = the estimated surface height),
    001 sec 4.5: lower until a vertical finger force above 2 N."""

    header: Header = Header(frame="base")
    place_m: Vec3
    surface_height_m: Finite


class PlaceResult(_ManipResult):
    contact_height_m: Finite | None = None


class CarryGoal(Message):
    """Carry what the gripper holds with the arm as it is (not folded) and move the carriage to the
    nearest height at which the arm and the held object are out of the omni and stereo cameras'
    lines of sight to the most of ``keep_in_view_m`` (base): where the user may click next (not in
    the papers; after a grasp the robot waits for the click that says where the object goes)."""

    header: Header = Header(frame="base")
    keep_in_view_m: list[Vec3] = Field(..., min_length=1, max_length=256)


class CarryResult(_ManipResult):
    carriage_height_m: Finite | None = Field(None, description="where the carriage was moved (None: not moved)")
    in_view: int = Field(0, ge=0, description="how many of the points are in the cameras' view at the end")
    in_view_before: int = Field(0, ge=0, description="... and were before the move")


class DeliverGoal(Message):
    """Hold the object out toward a person at ``target_m`` (base; e.g. below the detected face),
    release after ``release_after_s`` (robot time) or when a pull is felt (003 sec IV-B)."""

    header: Header = Header(frame="base")
    target_m: Vec3
    release: Literal["timer", "pull", "either"] = "either"
    release_after_s: Finite | None = Field(None, gt=0.0, le=120.0)


class DeliverResult(_ManipResult):
    released_by: Literal["timer", "pull", ""] = ""


class TouchGoal(Message):
    """Reach out and touch the wall point ``point_m`` (base) along ``normal_xy`` (the wall's
    normal, pointing toward the robot), 003 sec IV-A."""

    header: Header = Header(frame="base")
    point_m: Vec3
    normal_xy: tuple[Finite, Finite]


class TouchResult(_ManipResult):
    contact_m: Vec3 | None = None
    contact_force_n: Finite = 0.0


class StowGoal(Message):
    """Fold the arm into its driving pose (keeping what the gripper holds). With ``keep_in_view_m``
    (base), then move the carriage to the nearest height at which the folded arm, and what it
    holds, is out of the omni and stereo cameras' line of sight to that point (the two-step's
    request for a second click, 002 sec 4.2)."""

    header: Header = Header(frame="base")
    keep_in_view_m: Vec3 | None = None


class StowResult(_ManipResult):
    carriage_height_m: Finite | None = Field(None, description="where the carriage was moved to keep the point in "
                                             "view (None: not moved)")
