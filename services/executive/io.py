"""The executive's keys, declared once (services.common.io). `elle io executive` prints the table."""

from schemas.click import Click, ClickRequest, ClickStatus
from schemas.common import Heartbeat
from schemas.executive import BehaviourOutcome, ExecutiveState, StopRequest
from schemas.hw import EStopState, Odometry
from schemas.interface import ListenCmd
from schemas.manipulation import ArmMonitorEvent, GripperStatus
from schemas.navigation import BaseGateStatus, BaseStop
from schemas.specs import (
    INTERFACE_FACE_NEAR, MANIP_CARRY, MANIP_DELIVER, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_TOUCH, NAV_ALIGN_WALL,
    NAV_APPROACH_2008, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_COARSE, NAV_DOCK, NAV_DRIVE_TO, NAV_FINE, NAV_FOLLOW,
    NAV_MEDIUM, PERCEPTION_FEATURES, PERCEPTION_SCAN,
)

from services.common.io import Port, ServiceIO

USES = (PERCEPTION_SCAN, NAV_DRIVE_TO, NAV_COARSE, NAV_MEDIUM, NAV_FINE, NAV_FOLLOW, NAV_ALIGN_WALL, NAV_APPROACH_PERSON,
        NAV_BACK_AWAY, NAV_DOCK, NAV_APPROACH_2008, MANIP_GRASP, MANIP_PLACE, MANIP_DELIVER, MANIP_TOUCH, MANIP_STOW, MANIP_CARRY)
USED = frozenset(s.title for s in USES)

IO = ServiceIO(
    service="executive",
    inputs=(
        Port("interface/click", Click, "fifo(16)", doc="accepted clicks; one starts a behaviour when the robot waits for one, "
             "the answer to the robot's own request continues it, others are refused with the reason"),
        Port("interface/click/status", ClickStatus, "fifo(32)", doc="a click request of ours ended without a click "
             "(timed out, lost in an interface restart): the second-click wait fails with that reason"),
        Port("executive/stop", StopRequest, "fifo(8)", doc="cancel the running behaviour (`elle stop`)"),
        Port("manipulation/gripper", GripperStatus, "latest", 2.0, "the robot state (Free_To_Grasp / Object_In_Gripper); "
             "stale -> unknown, clicks refused"),
        Port("hw/base/odom", Odometry, "latest", 0.5, "the click is tracked in odom while the robot moves"),
        Port("hw/estop/state", EStopState, "latest", doc="latched -> every behaviour stops; clicks refused until released"),
        Port("navigation/gate", BaseGateStatus, "latest", doc="the gate's stops (reported)"),
        Port("manipulation/monitor", ArmMonitorEvent, "fifo(16)", doc="collision stops of the arm (reported in the timeline)"),
        Port("*/heartbeat", Heartbeat, "fifo(256)", doc="the monitors: a needed service's heartbeat older than "
             "`monitors.heartbeat_timeout_s` (wall) = hung"),
    ),
    outputs=(
        Port("executive/state", ExecutiveState, doc="robot state, mode, behaviour, step, progress, last reason; "
             "at `state_hz` and on every change"),
        Port("executive/outcome", BehaviourOutcome, doc="when a behaviour ends: outcome, reason, its steps"),
        Port("executive/click/status", ClickStatus, doc="each click taken, or refused with the reason"),
        Port("interface/click/request", ClickRequest, doc="the two-step approach's request for a second click (002 sec 4.2)"),
        Port("interface/listen", ListenCmd, doc="watch for the laser spot while waiting for a click, not while busy"),
        Port("navigation/stop/executive", BaseStop, doc="engaged while a safety monitor sees a fault"),
    ),
    calls=(INTERFACE_FACE_NEAR, PERCEPTION_FEATURES["classify"], PERCEPTION_FEATURES["grasp"], PERCEPTION_FEATURES["place"]),
    uses=USES,
    notes=("liveliness tokens of every service (`live/*`): a needed service's token gone -> stop, fail, wait",),
)
