"""Navigation's messages: the base-command gate, through which every velocity command goes to
``hw/base/cmd_vel`` (DESIGN sec 9: one owner per actuator, the safety stop on top), and the
motion primitive's action (`DriveGoal` -> `DriveFeedback`* -> `DriveResult`).

| key | direction | message |
|---|---|---|
| ``<ns>/navigation/cmd_vel/<source>`` | in | `BaseCmdVel` from a named source (config: its priority) |
| ``<ns>/navigation/stop/<monitor>`` | in | `BaseStop`: a named stop, latched until the same monitor clears it |
| ``<ns>/navigation/gate`` | out | `BaseGateStatus` on every change and at 2 Hz |
| ``<ns>/navigation/query/gate_status`` | query | `Empty` -> `BaseGateStatus` |
| ``<ns>/navigation/action/drive_to/...`` | action | `DriveGoal` -> `DriveFeedback`* -> `DriveResult` |
| ``<ns>/navigation/action/coarse/...`` | action | `CoarseGoal` -> `BehaviourFeedback`* -> `CoarseResult` |
| ``<ns>/navigation/action/medium/...`` | action | `MediumGoal` -> `BehaviourFeedback`* -> `MediumResult` |
| ``<ns>/navigation/action/fine/...`` | action | `FineGoal` -> `BehaviourFeedback`* -> `FineResult` |
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Pose2D, Struct, Vec3


class BaseStop(Message):
    """A named stop on the base gate: ``engaged`` zeroes the base until the same monitor sends
    ``engaged=False``; ``slow_factor`` < 1 with ``engaged=False`` only limits the speed."""

    header: Header = Header()
    engaged: bool = True
    reason: str = Field("", max_length=500)
    slow_factor: Finite = Field(1.0, ge=0.0, le=1.0)


class GateSource(Struct):
    name: str
    priority: int
    age_s: float | None = None
    fresh: bool = False
    linear_mps: float = 0.0
    angular_radps: float = 0.0


class BaseGateStatus(Message):
    """What the gate sends the base and why: the source that won, the stops on top."""

    header: Header = Header()
    active_source: str = ""
    linear_mps: float = 0.0
    angular_radps: float = 0.0
    stopped: bool = True
    reasons: list[str] = []
    sources: list[GateSource] = []
    lease_held: bool = False
    refused: int = 0


# -- the motion primitive (001 sec 4.3: turn, move straight ahead, turn) ------------------------------
DriveOutcome = Literal["reached", "blocked", "cancelled", "stale_input", "timeout", "refused"]


class DriveGoal(Message):
    """Drive to a pose: ``x_m``, ``y_m`` (and the final heading ``theta_rad`` if given) in
    ``frame`` (``odom``, or ``base`` now: converted to odom once, at the start). ``speed_mps``
    caps the cruise speed (None: the config's, 0.5 m/s). ``contact_permitted`` turns the safety
    screen off for this goal only, where contact is intended (docking to a table edge, touching
    a wall; 001 sec 4.6.2): it needs ``contact_reason``, is logged, and the speed is reduced."""

    header: Header = Header()
    x_m: Finite
    y_m: Finite
    theta_rad: Finite | None = None
    frame: Literal["odom", "base"] = "odom"
    speed_mps: Finite | None = Field(None, gt=0.0, le=2.0)
    contact_permitted: bool = False
    contact_reason: str = Field("", max_length=200)
    known_top_m: Finite | None = Field(None, ge=0.0, le=2.0, description=(
        "the top of the surface this drive approaches, from a scan (Medium and Fine Navigation): the safety screen "
        "then takes its obstacles as that surface and what stands on it, each at its own height; otherwise every "
        "obstacle may reach the folded gripper's height, which the downward-looking line cannot see"))
    reverse: bool = Field(False, description="drive backward to the position (the rear faces it): backing away "
                                             "(002 sec 4.5); blind (the laser looks ahead), so at most "
                                             "motion.max_reverse_m")


class DriveFeedback(Message):
    header: Header = Header()
    phase: Literal["turn", "drive", "final_turn", "done"] = "turn"
    pose: Pose2D = Pose2D()
    distance_m: Finite = 0.0
    linear_mps: Finite = 0.0
    angular_radps: Finite = 0.0
    screen: str = Field("", description="the safety screen's verdict: clear, slow or stop, and why")


class DriveResult(Message):
    """Where the drive stopped (``pose`` in odom) and why (``outcome``, ``reason``)."""

    header: Header = Header(frame="odom")
    outcome: DriveOutcome
    reason: str = ""
    pose: Pose2D = Pose2D()
    goal: Pose2D = Pose2D()
    distance_to_goal_m: Finite = 0.0
    heading_error_rad: Finite = 0.0
    travelled_m: Finite = 0.0
    turn_clear_backup_m: Finite = Field(0.0, ge=0.0, description=(
        "not in the papers: how far the base backed straight up (blind) because the safety screen stopped a turn "
        "in place with an obstacle inside the turning circle, all of it ahead (`motion.turn_clear_backups`)"))


# -- the 001 behaviours (001 sec 4.3.1-4.3.3) -----------------------------------------------------------
class CoarseGoal(Message):
    """Coarse Navigation (001 sec 4.3.1) toward a click (``click_m`` in ``frame``; a base click is
    put into odom once, at the start, and tracked there)."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"


class BehaviourFeedback(Message):
    """A behaviour's progress: its phase (face, scan, feature, drive) and, while it drives, the
    drive's feedback."""

    header: Header = Header()
    phase: str
    text: str = ""
    drive: DriveFeedback | None = None


class CoarseResult(Message):
    """Where Coarse Navigation stopped and why: ``outcome`` is the drive's (reached: 0.5 m from
    the closest obstacle or from the click), or ``perception_failed`` with the reason."""

    header: Header = Header(frame="odom")
    outcome: Literal["reached", "blocked", "cancelled", "stale_input", "timeout", "refused", "perception_failed"]
    reason: str = ""
    click_odom_m: Vec3
    click_base_m: Vec3 = Field((0.0, 0.0, 0.0), description="the click in base where the robot stopped (odometry)")
    scan_id: str = ""
    free_distance_m: Finite = 0.0
    drive_distance_m: Finite = 0.0
    obstacle_odom_m: Vec3 | None = None
    drive: DriveResult | None = None


class MediumGoal(Message):
    """Medium Navigation (001 sec 4.3.2) toward a click (``click_m`` in ``frame``)."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"


class MediumResult(Message):
    """Where Medium Navigation stopped: at the goal 40 cm from the front edge facing the click
    (``reached``), or stopped on an obstacle in the straight line and turned to face the click
    (``obstacle``: 001 sec 4.3.2 goes on to Fine Navigation from there); or the reason it could
    not."""

    header: Header = Header(frame="odom")
    outcome: Literal["reached", "obstacle", "blocked", "cancelled", "stale_input", "timeout", "refused",
                     "perception_failed"]
    reason: str = ""
    click_odom_m: Vec3
    click_base_m: Vec3 = (0.0, 0.0, 0.0)
    scan_id: str = ""
    surface_height_m: Finite = 0.0
    edge_point_odom_m: tuple[Finite, Finite] = (0.0, 0.0)
    goal_odom: Pose2D = Pose2D()
    pushed: bool = False
    drive: DriveResult | None = None


class FineGoal(Message):
    """Fine Navigation (001 sec 4.3.3) toward a click; ``surface_height_m`` (from Medium
    Navigation) puts the laser 20 cm above the surface for the grasp scan (default: the click's
    height). ``place``: the placement variant (approach the click, no object)."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"
    surface_height_m: Finite | None = None
    place: bool = False


class FineResult(Message):
    """Where Fine Navigation stopped, and whether the target (p_close, or the click) lies inside
    the overhead grasp workspace of 001 Fig. 8 (10-35 cm from the manipulator, +-45 deg), on the
    robot's own (odometry) estimate."""

    header: Header = Header(frame="odom")
    outcome: Literal["reached", "blocked", "cancelled", "stale_input", "timeout", "refused", "perception_failed"]
    reason: str = ""
    click_odom_m: Vec3
    target_odom_m: tuple[Finite, Finite] = (0.0, 0.0)
    used_object: bool = False
    scan_id: str = ""
    in_workspace: bool = False
    target_radius_m: Finite = 0.0
    target_angle_rad: Finite = 0.0
    drive: DriveResult | None = None
    surface_height_m: Finite | None = Field(None, description="the surface height Fine used: the grasp scan's own "
                                                              "(authoritative) when it could be measured")
    surface_source: str = Field("", description="grasp_scan, medium or click (and why the grasp scan's failed)")
    place_moved: bool = Field(False, description="place: perception moved the target behind the edge (001 sec 4.5)")
    place_ok: bool | None = Field(None, description="place: perception's placement pre-conditions (flat, clear above)")
    place_reason: str = ""


# -- the 2008 and Clickable-World behaviours (issue 10 items 3-4; the executive's contract) -------------
NavOutcome = Literal["reached", "obstacle", "blocked", "cancelled", "stale_input", "timeout", "refused",
                     "perception_failed", "second_click"]


class NavBehaviourResult(Message):
    """Where a navigation behaviour stopped and why. ``second_click``: the 2008 two-step approach
    stopped within 1.0 m and needs a second click (002 sec 4.3.1). Fields may be added."""

    header: Header = Header(frame="odom")
    outcome: NavOutcome
    reason: str = ""
    target_odom_m: Vec3 | None = None
    target_base_m: Vec3 | None = Field(None, description="the target in base where the robot stopped (odometry)")
    scan_id: str = ""
    drive: DriveResult | None = None
    target_distance_m: Finite | None = Field(None, description="the target's distance from the behaviour's reference "
                                                               "point where it stopped (robot's estimate): the front "
                                                               "(follow), the manipulator's mount (person, wall)")
    target_bearing_rad: Finite | None = Field(None, description="... and its bearing from the heading (0 = facing it)")
    wall_normal_base_xy: tuple[Finite, Finite] | None = Field(None, description="align_wall: the wall's unit normal "
                                                                                "(toward the robot) in base where it stopped")
    rms_m: Finite | None = Field(None, description="align_wall: the wall line's residual")
    extra_reverse_m: Finite | None = Field(None, description="back_away: how much farther it backed to turn clear "
                                                             "of what stood in its turning circle")
    h1_m: Finite | None = Field(None, description="dock: the fast sweep's surface height h1* (002 sec 4.2.1)")
    h2_m: Finite | None = Field(None, description="dock: the slow sweep's h2*, the laser's height while docking")
    edge_range_m: Finite | None = Field(None, description="dock: the edge's range from the laser in the last line "
                                                          "(12 cm when docked, 002 sec 4.3.1)")


class FollowGoal(Message):
    """Follow_Laserpoint (003 Fig. 8): drive so that the front of the robot just reaches the
    floor point ``point_m``."""

    header: Header = Header()
    point_m: Vec3
    frame: Literal["odom", "base"] = "base"


class AlignWallGoal(Message):
    """Wall alignment for Reachout_And_Touch (003 sec IV-A): face the wall near ``click_m`` along
    its least-squares line, perpendicular, at the arm's reach (``standoff_m``; None: config)."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"
    standoff_m: Finite | None = Field(None, gt=0.0, le=2.0)


class ApproachPersonGoal(Message):
    """The delivery approach (002 sec 4.5): to ``distance_m`` (None: 35 cm) from the face at
    ``face_m``, facing it."""

    header: Header = Header()
    face_m: Vec3
    frame: Literal["odom", "base"] = "base"
    distance_m: Finite | None = Field(None, gt=0.0, le=2.0)


class BackAwayGoal(Message):
    """Back away ``distance_m`` and turn ``turn_rad`` after a grasp (002 sec 4.5)."""

    header: Header = Header()
    distance_m: Finite = Field(0.40, ge=0.0, le=2.0)
    turn_rad: Finite = Field(3.141592653589793, ge=-6.3, le=6.3)


class DockGoal(Message):
    """Docking to a table edge (002 sec 4.2.1, 4.3.1): face the click, the zenither sweep (h1*,
    h2*), align with the edge, then drive with the laser level at h2* until the edge is 12 cm
    from the laser; the laser then moves up to clear the surface. Contact permitted (the screen
    off for that drive, logged), reduced speed. The result's ``target_odom_m`` is the edge's
    closest point (z = h2*), for the second step's `Approach2008Goal.edge_m`."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"


class Approach2008Goal(Message):
    """The 2008 two-step approach (002 sec 4.2): the first step (``second_click`` False) drives
    the potential field (attractive at the click, repulsive from the laser's obstacles, the
    safety screen on) to within 1.0 m of the click and ends ``second_click``; the second step
    (the second click) servoes on the level laser to the highest-weight connected component
    (weights N(p, sigma), perception's ``locate_2d``) and stops 15 cm from it. On the floor
    (the click below 0.3 m) the laser is 2 cm above the floor; on a surface the robot has docked
    (``surface_height_m`` = the dock's h2*, ``edge_m`` = the dock's edge point, in ``frame``):
    the laser 2 cm above it and no forward motion closer than 12 cm to the edge (002 sec 4.3.1)."""

    header: Header = Header()
    click_m: Vec3
    frame: Literal["odom", "base"] = "base"
    second_click: bool = False
    surface_height_m: Finite | None = Field(None, ge=0.0, le=1.0)
    edge_m: Vec3 | None = None
