"""Navigation's keys, declared once (services.common.io). `elle io navigation` prints the table."""

from schemas.hw import BaseCmdVel, EStopState, LaserScan, Odometry, TiltCmd, TiltState, ZenitherCmd, ZenitherState
from schemas.navigation import BaseGateStatus, BaseStop
from schemas.specs import (
    BASE_GATE_STATUS, HW_LEASE, NAV_ALIGN_WALL, NAV_APPROACH_2008, NAV_APPROACH_PERSON, NAV_BACK_AWAY, NAV_COARSE, NAV_DOCK,
    NAV_DRIVE_TO, NAV_FINE, NAV_FOLLOW, NAV_MEDIUM, PERCEPTION_FEATURES, PERCEPTION_LOCATE_2D, PERCEPTION_SCAN,
    PERCEPTION_SWEEP_2008,
)

from services.common.io import Port, ServiceIO

IO = ServiceIO(
    service="navigation",
    inputs=(
        Port("navigation/cmd_vel/*", BaseCmdVel, "fifo(256)", doc="a named source's velocity (its priority in config); "
             "stale after `gate.source_timeout_s` (0.25 s robot time) -> counts for nothing"),
        Port("navigation/stop/*", BaseStop, "fifo(64)", doc="a named monitor's stop, latched until it clears it"),
        Port("hw/estop/state", EStopState, "latest", doc="the estop zeroes the gate too"),
        Port("hw/base/odom", Odometry, "latest", 0.2, "every drive's pose (`motion.odom_max_age_s`): stale -> the base stops"),
        Port("hw/laser/scan", LaserScan, "latest", 0.15, "the safety screen, every line while a drive runs "
             "(`screen.line_max_age_s`): stale -> stop; the level laser of dock and approach_2008's second step"),
        Port("hw/zenither/state", ZenitherState, "latest", 0.5, "the carriage at the screen's 0.9 m before a drive"),
        Port("hw/tilt/state", TiltState, "latest", 0.5, "the laser tilted down before a drive"),
    ),
    outputs=(
        Port("hw/base/cmd_vel", BaseCmdVel, doc="the gate's output at `gate.rate_hz` (robot time), under the base lease"),
        Port("navigation/gate", BaseGateStatus, doc="on change and at `gate.status_hz`"),
        Port("hw/zenither/cmd", ZenitherCmd, doc="during a drive, under its lease: the screen's carriage height; "
             "h2* while docking, 2 cm above the floor or the surface in approach_2008's second step"),
        Port("hw/tilt/cmd", TiltCmd, doc="during a drive, under its lease: the screen's tilt"),
    ),
    serves=(BASE_GATE_STATUS,),
    calls=(HW_LEASE, PERCEPTION_FEATURES["coarse"], PERCEPTION_FEATURES["approach"], PERCEPTION_FEATURES["fine"],
           PERCEPTION_FEATURES["surface"], PERCEPTION_FEATURES["place"], PERCEPTION_FEATURES["wall_line"], PERCEPTION_LOCATE_2D),
    actions=(NAV_DRIVE_TO, NAV_COARSE, NAV_MEDIUM, NAV_FINE, NAV_FOLLOW, NAV_BACK_AWAY, NAV_APPROACH_PERSON, NAV_ALIGN_WALL,
             NAV_DOCK, NAV_APPROACH_2008),
    uses=(PERCEPTION_SCAN, PERCEPTION_SWEEP_2008),
)
