"""Perception's keys, declared once (services.common.io). `elle io perception` prints the table."""

from schemas.hw import EStopState, Image, LaserScan, Odometry, TiltCmd, TiltState, ZenitherCmd, ZenitherState
from schemas.perception import ScanResult
from schemas.specs import HW_LEASE, PERCEPTION_FEATURES, PERCEPTION_HAND_SEGMENT, PERCEPTION_LOCATE_2D, PERCEPTION_SCAN, PERCEPTION_SWEEP_2008

from services.common.io import Port, ServiceIO

IO = ServiceIO(
    service="perception",
    inputs=(
        Port("hw/zenither/state", ZenitherState, "latest", 0.5, "carriage height: scan start, manipulator position"),
        Port("hw/tilt/state", TiltState, "latest", 0.5, "the servo's encoder"),
        Port("hw/base/odom", Odometry, "latest", 0.5, "the scan's pose in odom at its start and end"),
        Port("hw/laser/scan", LaserScan, "fifo(4096)", doc="subscribed only during a scan or a sweep2008 pass; lines outside the laser's "
             "beams, tilt or carriage range are rejected and counted"),
        Port("hw/cam/hand/image", Image, "latest", doc="subscribed only during a hand_segment query (002 sec 4.4.2): "
             "the first frame stamped at or after the request's after_s"),
        Port("hw/estop/state", EStopState, "latest", doc="no scan while engaged; a running scan fails with its reason"),
    ),
    outputs=(
        Port("hw/zenither/cmd", ZenitherCmd, doc="during a scan, under its lease"),
        Port("hw/tilt/cmd", TiltCmd, doc="during a scan, under its lease"),
        Port("perception/scan", ScanResult, doc="every scan, only while subscribed"),
        *(Port(f"perception/{name}", spec.Reply, doc="each reply, only while subscribed")
          for name, spec in PERCEPTION_FEATURES.items()),
    ),
    serves=(*PERCEPTION_FEATURES.values(), PERCEPTION_LOCATE_2D, PERCEPTION_HAND_SEGMENT),
    actions=(PERCEPTION_SCAN, PERCEPTION_SWEEP_2008),
    calls=(HW_LEASE,),
)
