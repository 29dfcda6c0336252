"""Manipulation's keys, declared once (services.common.io). `elle io manipulation` prints the table."""

from schemas.hw import (
    ArmCmd, ArmState, EStopState, FingerWrenches, ForcePlateWrench, GripperCmd, GripperState, PalmIR, ZenitherCmd,
    ZenitherState,
)
from schemas.manipulation import ArmMonitorEvent, GripperStatus
from schemas.specs import HW_LEASE, MANIP_DELIVER, PERCEPTION_HAND_SEGMENT, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_CARRY, MANIP_TOUCH

from services.common.io import Port, ServiceIO

IO = ServiceIO(
    service="manipulation",
    inputs=(
        Port("hw/arm/state", ArmState, "latest", 0.2, "every motion (`motion.state_max_age_s`): stale -> the arm stops"),
        Port("hw/gripper/state", GripperState, "latest", 0.2, "the aperture: the grasp's close, the gripper state"),
        Port("hw/zenither/state", ZenitherState, "latest", 0.5, "the carriage height (the arm's base)"),
        Port("hw/fingers/wrench", FingerWrenches, "latest", 0.25, "the finger forces at sensor rate: the grasp, the place, "
             "the gripper state and the collision monitor (`monitor.sensor_max_age_s`): stale -> the arm stops"),
        Port("hw/forceplate/wrench", ForcePlateWrench, "latest", 0.25, "the collision monitor's force plate (001 sec 4.6.3) "
             "and the descent's contact"),
        Port("hw/palm_ir", PalmIR, "latest", 0.25, "the descent's 'object between the fingers' (001 sec 4.4.1)"),
        Port("hw/estop/state", EStopState, "latest", doc="a latched estop ends an action `estop`, its reason in the result"),
    ),
    outputs=(
        Port("hw/arm/cmd", ArmCmd, doc="during an action, under its lease"),
        Port("hw/gripper/cmd", GripperCmd, doc="during an action, under its lease"),
        Port("hw/zenither/cmd", ZenitherCmd, doc="during a grasp, place, deliver or touch, under its lease"),
        Port("manipulation/gripper", GripperStatus, doc="holding / empty from the finger forces and aperture, and "
             "`arm_stowed` (the arm in its driving pose, within `motion.stowed_tolerance_rad`), at `gripper.rate_hz` "
             "(5 Hz) and on change"),
        Port("manipulation/monitor", ArmMonitorEvent, doc="a collision stop of the monitor (001 sec 4.6.3)"),
    ),
    calls=(HW_LEASE, PERCEPTION_HAND_SEGMENT),
    actions=(MANIP_GRASP, MANIP_PLACE, MANIP_DELIVER, MANIP_TOUCH, MANIP_STOW, MANIP_CARRY),
)
