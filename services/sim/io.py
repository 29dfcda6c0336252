"""The sim's keys, declared once (services.common.io): the hardware interface of DESIGN sec 5
plus the sim-only keys. `python -m services.cli io sim` prints the README's table."""

from schemas.hw import (
    ArmCmd, ArmState, BaseCmdVel, EStop, EStopRelease, EStopState, FingerWrenches, ForcePlateWrench, GripperCmd, GripperState, Image,
    LaserScan, LeaseAlive, Odometry, PalmIR, PanTiltCmd, PanTiltState, TiltCmd, TiltState, ZenitherCmd, ZenitherState,
)
from schemas.sim import Clock, LaserPointerCmd, Truth
from schemas.specs import HW_LEASE, SIM_RESET, SIM_SNAPSHOT, SIM_SPAWN

from services.common.io import Port, ServiceIO

LEASED = "latest; applied only with the actuator's current lease (`hw/lease`)"

IO = ServiceIO(
    service="sim",
    inputs=(
        Port("hw/base/cmd_vel", BaseCmdVel, LEASED, doc="watchdog: stale after 0.25 s of sim time -> the base stops"),
        Port("hw/zenither/cmd", ZenitherCmd, LEASED),
        Port("hw/tilt/cmd", TiltCmd, LEASED),
        Port("hw/arm/cmd", ArmCmd, LEASED),
        Port("hw/gripper/cmd", GripperCmd, LEASED),
        Port("hw/pantilt/cmd", PanTiltCmd, LEASED),
        Port("hw/estop", EStop, "fifo(16)", doc="latched stop of every actuator; while latched, commands are "
             "discarded (never replayed on release); a reset or a restart keeps it latched; engaged=False is refused here"),
        Port("hw/estop/release", EStopRelease, "fifo(16)", doc="the only release of the estop latch (the operator's key)"),
        Port("sim/laser_pointer", LaserPointerCmd, "fifo(16)", doc="the simulated user's laser pointer"),
        Port("*/lease_alive", LeaseAlive, "fifo(256)", doc="lease holders' alive beats (50 Hz wall): a holder silent for "
             "`lease_alive_timeout_s` (0.1 s wall) has its zenither / tilt / arm / pan-tilt motion paused until heard again "
             "(a granted lease request counts as heard from)"),
    ),
    outputs=(
        Port("sim/clock", Clock, doc="sim time and the measured real-time factor, 100 Hz; never goes back (a reset keeps "
             "the time, a restarted sim resumes at the previous one's promise in the run folder, or without one in the "
             "stack's folder under the temp folder)"),
        Port("hw/base/odom", Odometry, doc="wheel odometry in `odom` (drifting), 50 Hz"),
        Port("hw/zenither/state", ZenitherState, doc="50 Hz"),
        Port("hw/tilt/state", TiltState, doc="0.3 deg encoder, 50 Hz"),
        Port("hw/arm/state", ArmState, doc="50 Hz"),
        Port("hw/gripper/state", GripperState, doc="50 Hz"),
        Port("hw/pantilt/state", PanTiltState, doc="50 Hz"),
        Port("hw/fingers/wrench", FingerWrenches, doc="100 Hz"),
        Port("hw/forceplate/wrench", ForcePlateWrench, doc="100 Hz"),
        Port("hw/palm_ir", PalmIR, doc="100 Hz"),
        Port("hw/laser/scan", LaserScan, doc="one line, with the tilt and carriage height at its time; at the robot description's LaserSpec.line_rate_hz (20 Hz, 001 sec 3.2)"),
        Port("hw/estop/state", EStopState, doc="on change and 1 Hz"),
        Port("hw/cam/*/image", Image, doc="omni, stereo_left, stereo_right, hand: 10 Hz, only while subscribed"),
        Port("sim/truth/state", Truth, doc="ground truth: the evaluation harness and tests only; 10 Hz while subscribed"),
    ),
    serves=(HW_LEASE, SIM_RESET, SIM_SPAWN, SIM_SNAPSHOT),
    notes=("sensors nobody subscribes to are neither computed nor sent (Zenoh matching status)",),
    eval_only=("sim/truth/**",),  # the secure stack: only the eval identity reads the ground truth
)
