"""Typed interface specs: every action and query of the system, declared once.

A server and its clients are made from the same spec, so the key, the request type and the
reply type are never typed twice (and never disagree):

    from schemas.specs import PERCEPTION_SCAN, PERCEPTION_FEATURES
    server = ActionServer(bus, PERCEPTION_SCAN, handler)           # perception
    client = ActionClient(bus, PERCEPTION_SCAN)                    # anyone
    reply = await bus.ask(PERCEPTION_FEATURES["surface"], FeatureRequest(click_m=(1, 0, .7)))

`ALL_ACTIONS` and `ALL_QUERIES` list every spec (a unit test checks that no two share a key).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, TypeVar

from pydantic import BaseModel

from schemas.common import Ack, Empty
from schemas.hw import LeaseReply, LeaseRequest
from schemas.interface import FaceNearReply, FaceNearRequest
from schemas.keys import Keys
from schemas.navigation import (
    BaseGateStatus, BehaviourFeedback, CoarseGoal, CoarseResult, DriveFeedback, DriveGoal, DriveResult, FineGoal, FineResult,
    MediumGoal, MediumResult, NavBehaviourResult, FollowGoal, AlignWallGoal, ApproachPersonGoal, BackAwayGoal, DockGoal,
    Approach2008Goal,
)
from schemas.manipulation import (
    CarryGoal, CarryResult, DeliverGoal, DeliverResult, GraspGoal, GraspResult, ManipFeedback, PlaceGoal, PlaceResult,
    StowGoal, StowResult, TouchGoal, TouchResult,
)
from schemas.perception import (
    ApproachReply,
    ClassifyReply,
    CoarseReply,
    FeatureRequest,
    FineReply,
    GraspReply,
    HandSegmentReply,
    HandSegmentRequest,
    Locate2DReply,
    Locate2DRequest,
    ObjectsReply,
    PlaceReply,
    SafetyReply,
    ScanFeedback,
    ScanGoal,
    ScanResult,
    SurfaceReply,
    Sweep2008Feedback,
    Sweep2008Goal,
    Sweep2008Result,
    WallLineReply,
)
from schemas.sim import ResetRequest, SnapshotReply, SnapshotRequest, SpawnBoxReply, SpawnBoxRequest
from schemas.supervisor import ServiceRequest, StackStatus

G = TypeVar("G", bound=BaseModel)
F = TypeVar("F", bound=BaseModel)
R = TypeVar("R", bound=BaseModel)
Q = TypeVar("Q", bound=BaseModel)
P = TypeVar("P", bound=BaseModel)


@dataclass(frozen=True)
class ActionSpec(Generic[G, F, R]):
    """An action ``<ns>/<service>/action/<name>/...`` (layout in `schemas.action`)."""

    service: str
    name: str
    Goal: type[G]
    Feedback: type[F]
    Result: type[R]
    doc: str = ""

    def key(self, keys: Keys, *parts: str) -> str:
        return keys.action(self.service, self.name, *parts)

    @property
    def title(self) -> str:
        return f"{self.service}/{self.name}"


@dataclass(frozen=True)
class QuerySpec(Generic[Q, P]):
    """A query (Zenoh queryable). The key is ``<ns>/<service>/query/<name>`` unless ``path``
    names it (the hardware, sim and supervisor keep their short keys)."""

    service: str
    name: str
    Request: type[Q]
    Reply: type[P]
    doc: str = ""
    path: tuple[str, ...] = field(default=())

    def key(self, keys: Keys, *extra: str) -> str:
        if self.path:
            return keys._k(*self.path, *extra)
        return "/".join((keys.query(self.service, self.name), *extra))

    @property
    def title(self) -> str:
        return "/".join(self.path) if self.path else f"{self.service}/query/{self.name}"


# -- perception ----------------------------------------------------------------------------------
PERCEPTION_SCAN = ActionSpec("perception", "scan", ScanGoal, ScanFeedback, ScanResult,
                             "a 3D scan with the tilting laser or the zenither (001 sec 3.2, 002 sec 4.2.1)")

_FEATURE_REPLIES: dict[str, tuple[type[BaseModel], str]] = {
    "surface": (SurfaceReply, "flat surface height at a click (001 sec 4.2.1)"),
    "objects": (ObjectsReply, "objects segmented on the surface (001 sec 4.2.2)"),
    "grasp": (GraspReply, "the overhead grasp feature and its pre-conditions (001 sec 4.4)"),
    "place": (PlaceReply, "a placement point and its pre-conditions (001 sec 4.5)"),
    "approach": (ApproachReply, "Medium Navigation's edge point and approach direction (001 sec 4.3.2)"),
    "fine": (FineReply, "Fine Navigation's p_close (001 sec 4.3.3)"),
    "coarse": (CoarseReply, "Coarse Navigation's free distance (001 sec 4.3.1)"),
    "safety": (SafetyReply, "the safety screen on a scan (001 sec 4.6.2)"),
    "classify": (ClassifyReply, "table vs wall on a zenither sweep (003 sec IV)"),
    "wall_line": (WallLineReply, "the least-squares wall line (003 sec IV-A)"),
}
PERCEPTION_FEATURES: dict[str, QuerySpec] = {
    name: QuerySpec("perception", name, FeatureRequest, reply, doc) for name, (reply, doc) in _FEATURE_REPLIES.items()
}
PERCEPTION_SWEEP_2008 = ActionSpec("perception", "sweep2008", Sweep2008Goal, Sweep2008Feedback, Sweep2008Result,
                                   "the two-pass zenither sweep: h1* over the full travel, h2* over h1* +- 5 cm, "
                                   "Eq. 1-6 (002 sec 4.2.1)")
PERCEPTION_LOCATE_2D = QuerySpec("perception", "locate_2d", Locate2DRequest, Locate2DReply,
                                 "the 2D-scan object locator on one laser line: the highest-weight connected "
                                 "component, weights N(p_l, sigma) (002 sec 4.2)")
PERCEPTION_HAND_SEGMENT = QuerySpec("perception", "hand_segment", HandSegmentRequest, HandSegmentReply,
                                    "the eye-in-hand visual segmentation (EM, two Gaussians) of the next hand camera "
                                    "frame, its ellipse on a plane in base (002 sec 4.4.2)")

# -- interface -------------------------------------------------------------------------------------
INTERFACE_FACE_NEAR = QuerySpec("interface", "face_near", FaceNearRequest, FaceNearReply,
                                "a face within the cylinder of radius t_f around a point (003 sec III)")

# -- the hardware (any driver) -------------------------------------------------------------------
HW_LEASE = QuerySpec("hw", "lease", LeaseRequest, LeaseReply,
                     "acquire / renew / release an actuator's lease: one owner per actuator",
                     path=("hw", "lease"))

# -- navigation ----------------------------------------------------------------------------------
BASE_GATE_STATUS = QuerySpec("navigation", "gate_status", Empty, BaseGateStatus,
                             "the base-command gate: sources, the active one, the stops on top")
NAV_DRIVE_TO = ActionSpec("navigation", "drive_to", DriveGoal, DriveFeedback, DriveResult,
                          "turn, drive straight, turn to a pose in odom or base (001 sec 4.3), safety screen on")
NAV_COARSE = ActionSpec("navigation", "coarse", CoarseGoal, BehaviourFeedback, CoarseResult,
                        "Coarse Navigation: face the click, scan, drive to 0.5 m from the obstacle or the click (001 sec 4.3.1)")
NAV_MEDIUM = ActionSpec("navigation", "medium", MediumGoal, BehaviourFeedback, MediumResult,
                        "Medium Navigation: edge scan, to 40 cm from the front edge, face the click (001 sec 4.3.2)")
NAV_FINE = ActionSpec("navigation", "fine", FineGoal, BehaviourFeedback, FineResult,
                      "Fine Navigation: to 40 cm from the click, grasp scan, manipulator 17 cm from p_close (001 sec 4.3.3)")

NAV_FOLLOW = ActionSpec("navigation", "follow", FollowGoal, BehaviourFeedback, NavBehaviourResult,
                        "Follow_Laserpoint: the front of the robot just reaches the floor point (003 Fig. 8)")
NAV_ALIGN_WALL = ActionSpec("navigation", "align_wall", AlignWallGoal, BehaviourFeedback, NavBehaviourResult,
                            "face the wall perpendicular at the arm's reach (003 sec IV-A)")
NAV_APPROACH_PERSON = ActionSpec("navigation", "approach_person", ApproachPersonGoal, BehaviourFeedback, NavBehaviourResult,
                                 "the delivery approach to 35 cm from the face (002 sec 4.5)")
NAV_BACK_AWAY = ActionSpec("navigation", "back_away", BackAwayGoal, BehaviourFeedback, NavBehaviourResult,
                           "back away 40 cm and turn 180 deg after a grasp (002 sec 4.5)")
NAV_DOCK = ActionSpec("navigation", "dock", DockGoal, BehaviourFeedback, NavBehaviourResult,
                      "dock to a table edge: zenither sweep (h1*, h2*), drive with the laser at h2* until the edge is 12 cm "
                      "away (002 sec 4.2.1, 4.3.1), contact permitted")
NAV_APPROACH_2008 = ActionSpec("navigation", "approach_2008", Approach2008Goal, BehaviourFeedback, NavBehaviourResult,
                               "the 2008 two-step approach: potential field to 1.0 m, second click, the laser-guided step to "
                               "15 cm from the object (002 sec 4.2)")

# -- manipulation --------------------------------------------------------------------------------
MANIP_GRASP = ActionSpec("manipulation", "grasp", GraspGoal, ManipFeedback, GraspResult,
                         "the overhead grasp with force-sensing fingers (001 sec 4.4.1) or the eye-in-hand grasp (002 sec 4.4)")
MANIP_PLACE = ActionSpec("manipulation", "place", PlaceGoal, ManipFeedback, PlaceResult,
                         "lower until a vertical finger force above 2 N, release, retreat (001 sec 4.5)")
MANIP_DELIVER = ActionSpec("manipulation", "deliver", DeliverGoal, ManipFeedback, DeliverResult,
                           "hold the object out to a person, release on a pull or after a time (003 sec IV-B)")
MANIP_TOUCH = ActionSpec("manipulation", "touch", TouchGoal, ManipFeedback, TouchResult,
                         "reach out and touch a wall point along its normal (003 sec IV-A)")
MANIP_STOW = ActionSpec("manipulation", "stow", StowGoal, ManipFeedback, StowResult,
                        "fold the arm into its driving pose; with `keep_in_view_m`, the carriage out of the cameras' view of that point")
MANIP_CARRY = ActionSpec("manipulation", "carry", CarryGoal, ManipFeedback, CarryResult,
                         "keep the arm as it is; the carriage to where the arm and the held object hide the fewest of the points from the cameras")

# -- sim only ------------------------------------------------------------------------------------
SIM_RESET = QuerySpec("sim", "reset", ResetRequest, Ack, "load a scenario (sim only)", path=("sim", "reset"))
SIM_SPAWN = QuerySpec("sim", "spawn", SpawnBoxRequest, SpawnBoxReply,
                      "drop a box onto the floor while the sim runs: the pop-up obstacle (sim only; eval and tests only)",
                      path=("sim", "spawn"))
SIM_SNAPSHOT = QuerySpec("sim", "snapshot", SnapshotRequest, SnapshotReply, "PNGs of the scene and cameras (sim only)",
                         path=("sim", "snapshot"))

# -- supervisor ----------------------------------------------------------------------------------
SUPERVISOR_STATUS = QuerySpec("supervisor", "status", Empty, StackStatus, "the stack's services", path=("supervisor", "status"))
SUPERVISOR_RESTART = QuerySpec("supervisor", "restart", ServiceRequest, Ack, "restart one service", path=("supervisor", "restart"))
SUPERVISOR_DOWN = QuerySpec("supervisor", "down", Empty, Ack, "stop the stack", path=("supervisor", "down"))

ALL_ACTIONS: tuple[ActionSpec, ...] = (
    PERCEPTION_SCAN, PERCEPTION_SWEEP_2008, NAV_DRIVE_TO, NAV_COARSE, NAV_MEDIUM, NAV_FINE, NAV_FOLLOW, NAV_ALIGN_WALL, NAV_APPROACH_PERSON,
    NAV_BACK_AWAY, NAV_DOCK, NAV_APPROACH_2008, MANIP_GRASP, MANIP_PLACE, MANIP_DELIVER, MANIP_TOUCH, MANIP_STOW, MANIP_CARRY,
)
ALL_QUERIES: tuple[QuerySpec, ...] = (
    *PERCEPTION_FEATURES.values(), PERCEPTION_LOCATE_2D, PERCEPTION_HAND_SEGMENT, INTERFACE_FACE_NEAR, HW_LEASE, BASE_GATE_STATUS,
    SIM_RESET, SIM_SPAWN, SIM_SNAPSHOT, SUPERVISOR_STATUS, SUPERVISOR_RESTART, SUPERVISOR_DOWN,
)
