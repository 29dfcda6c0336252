"""The hardware interface (DESIGN.md section 5): what the sim provides and a real driver would.

Keys are under ``<ns>/hw/`` (see `schemas.keys`). Commands are "in" to the hardware, states
"out". Every command key has a watchdog on the hardware side where the design asks for one
(`BaseCmdVel` goes stale after ~0.25 s and the base stops).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from schemas.codec import Message, NDArray
from schemas.common import Finite, Header, Pose2D, Struct, Transform4, Wrench

ARM_JOINTS = ("base_yaw", "shoulder", "elbow", "wrist_pitch", "wrist_roll")
"""The Katana 6M-like arm's five joints, in the order of every arm array."""

ACTUATORS = ("base", "zenither", "tilt", "arm", "gripper", "pantilt")
"""Every commanded actuator. Each has one owner at a time: a command is applied only when its
``lease_id`` is the actuator's current lease (`LeaseRequest` on ``hw/lease``); see
docs/architecture.md, "Who owns what"."""
Actuator = Literal["base", "zenither", "tilt", "arm", "gripper", "pantilt"]


def _lease_field():  # a fresh FieldInfo per model
    return Field("", max_length=64, description="the commanding owner's lease id (hw/lease)")


Float32Vec = Annotated[np.ndarray, NDArray("float32", (None,))]
MAX_LASER_BEAMS = 8192
"""A line has at most this many beams (the UTM-30LX has 1,081)."""


def _laser_ranges(r: np.ndarray) -> None:
    if r.shape[0] > MAX_LASER_BEAMS:
        raise ValueError(f"a laser line has at most {MAX_LASER_BEAMS} beams, not {r.shape[0]}")
    if r.size and bool(np.any(r < 0.0)):
        raise ValueError("negative range in ranges_m (NaN is no return)")


LaserRanges = Annotated[np.ndarray, NDArray("float32", (None,), check=_laser_ranges)]
"""Ranges (m); NaN (and +inf) mean no return; never negative."""
Arm5 = Annotated[np.ndarray, NDArray("float64", (5,), finite=True, max_abs=100.0)]


class BaseCmdVel(Message):
    """Velocity command of the differential-drive base, in ``base``."""

    header: Header = Header(frame="base")
    linear_mps: Finite = Field(0.0, ge=-2.0, le=2.0, description="forward speed; 2 m/s is EL-E's max")
    angular_radps: Finite = Field(0.0, ge=-6.0, le=6.0)
    lease_id: str = _lease_field()


class Odometry(Message):
    """Wheel odometry: pose in ``odom`` (drifts, as wheel odometry does), twist in ``base``."""

    header: Header = Header(frame="odom")
    pose: Pose2D = Pose2D()
    linear_mps: Finite = 0.0
    angular_radps: Finite = 0.0


class ZenitherCmd(Message):
    """Target height of the laser on the carriage above the floor (0.02 .. 0.925 m)."""

    header: Header = Header()
    height_m: Finite = Field(ge=0.0, le=1.0)
    lease_id: str = _lease_field()


class ZenitherState(Message):
    header: Header = Header()
    height_m: Finite
    velocity_mps: Finite = 0.0
    target_m: Finite = 0.0
    moving: bool = False


class TiltCmd(Message):
    """Laser tilt servo: target angle (rad, positive = laser looks down) and slew speed."""

    header: Header = Header()
    angle_rad: Finite = Field(ge=-1.7, le=1.7)
    speed_radps: Finite = Field(1.0, gt=0.0, le=10.0)
    lease_id: str = _lease_field()


class TiltState(Message):
    """Encoder reading of the tilt servo (0.3 deg resolution on EL-E's Dynamixel RX-28)."""

    header: Header = Header()
    angle_rad: Finite
    velocity_radps: Finite = 0.0
    target_rad: Finite = 0.0
    moving: bool = False


class LaserScan(Message):
    """One line of the Hokuyo UTM-30LX-like range finder (270 deg, 0.25 deg steps).

    ``ranges_m[i]`` is at angle ``angle_min_rad + i * angle_increment_rad`` in the laser's own
    frame (x forward, counter-clockwise positive); NaN is no return. ``tilt_rad`` and
    ``carriage_height_m`` are the servo angle and laser height at the line's time, so the line
    can be placed in ``base`` with the robot description.
    """

    header: Header = Header(frame="laser")
    angle_min_rad: Finite = Field(ge=-3.1416, le=3.1416)
    angle_increment_rad: Finite = Field(gt=0.0, le=0.1)
    range_min_m: Finite = Field(0.1, ge=0.0, le=1000.0)
    range_max_m: Finite = Field(30.0, gt=0.0, le=1000.0)
    ranges_m: LaserRanges
    intensities: Float32Vec | None = None
    tilt_rad: Finite = Field(0.0, ge=-3.1416, le=3.1416)
    carriage_height_m: Finite = Field(0.0, ge=-1.0, le=3.0)
    scan_time_s: Finite = Field(0.025, gt=0.0, le=10.0)

    @model_validator(mode="after")
    def _same_length(self) -> "LaserScan":
        if self.intensities is not None and self.intensities.shape != self.ranges_m.shape:
            raise ValueError("intensities and ranges_m differ in length")
        if self.range_min_m >= self.range_max_m:
            raise ValueError("range_min_m must be below range_max_m")
        if self.angle_min_rad + self.angle_increment_rad * max(0, len(self.ranges_m) - 1) > 3.1416 + 1e-6:
            raise ValueError("the line's beams go past +pi (angle_min_rad + n * angle_increment_rad)")
        return self


class ArmCmd(Message):
    """Joint targets of the 5-DoF arm, in `ARM_JOINTS` order (rad)."""

    header: Header = Header()
    positions_rad: Arm5
    max_speed_radps: Finite = Field(1.0, gt=0.0, le=5.0)
    joint_speeds_radps: Arm5 | None = Field(None, description="per-joint slew limits (rad/s; each clipped to (0, "
                                            "max_speed_radps]): speeds in proportion to each joint's distance make the "
                                            "joints arrive together, so a streamed Cartesian path stays on its line; None: "
                                            "max_speed_radps for every joint")
    lease_id: str = _lease_field()


class ArmState(Message):
    header: Header = Header()
    positions_rad: Arm5
    velocities_radps: Arm5
    efforts_nm: Arm5
    target_rad: Arm5
    at_target: bool = False


class GripperCmd(Message):
    """Opening between the fingers (m, 0 .. 0.12) and the closing effort limit (N)."""

    header: Header = Header()
    aperture_m: Finite = Field(ge=0.0, le=0.15)
    effort_n: Finite = Field(10.0, ge=0.0, le=40.0)
    lease_id: str = _lease_field()


class GripperState(Message):
    header: Header = Header()
    aperture_m: Finite
    velocity_mps: Finite = 0.0
    effort_n: Finite = 0.0
    target_m: Finite = 0.0


class FingerWrenches(Message):
    """The two fingers' 6-axis force/torque sensors (ATI Nano25 on EL-E), each in its finger frame."""

    header: Header = Header()
    left: Wrench
    right: Wrench


class ForcePlateWrench(Message):
    """The 6-axis force plate under the arm (AMTI HE6X6: 89 N z, 44 N x/y)."""

    header: Header = Header(frame="forceplate")
    wrench: Wrench


class PalmIR(Message):
    """IR beam between the fingers: blocked when something is between them."""

    header: Header = Header()
    blocked: bool
    range_m: Finite | None = None


class CameraIntrinsics(Struct):
    """Pinhole intrinsics (pixels) in the OpenCV convention: x right, y down, z forward."""

    fx: Finite = Field(gt=0.0)
    fy: Finite = Field(gt=0.0)
    cx: Finite
    cy: Finite


IMAGE_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}
IMAGE_COMPRESSED = ("jpeg", "png")
IMAGE_SIGNATURES = {"jpeg": b"\xff\xd8\xff", "png": b"\x89PNG\r\n\x1a\n"}
"""The first bytes of a compressed image (a payload without them is refused where it is decoded;
one that has them and still does not decode fails `Image.to_array` with ValueError)."""


class Image(Message):
    """A camera frame: raw (`rgb8`, `bgr8`, `mono8`) or compressed (`jpeg`, `png`) bytes, with
    its intrinsics and the camera's pose in ``base`` at capture time (OpenCV optical frame)."""

    header: Header = Header()
    camera: str
    width: int = Field(gt=0, le=8192)
    height: int = Field(gt=0, le=8192)
    encoding: Literal["rgb8", "bgr8", "mono8", "jpeg", "png"] = "rgb8"
    data: bytes
    intrinsics: CameraIntrinsics
    T_camera_in_base: Transform4

    @model_validator(mode="after")
    def _size_matches(self) -> "Image":
        sig = IMAGE_SIGNATURES.get(self.encoding)
        if sig is not None and not self.data.startswith(sig):
            raise ValueError(f"{self.encoding} data does not start with the {self.encoding} signature")
        channels = IMAGE_CHANNELS.get(self.encoding)
        if channels is not None and len(self.data) != self.width * self.height * channels:
            raise ValueError(
                f"{self.encoding} image of {self.width}x{self.height} needs "
                f"{self.width * self.height * channels} bytes, has {len(self.data)}"
            )
        return self

    def to_array(self) -> np.ndarray:
        """Decoded pixels, HxWxC uint8 (RGB for colour images)."""
        if self.encoding in IMAGE_CHANNELS:
            c = IMAGE_CHANNELS[self.encoding]
            arr = np.frombuffer(self.data, np.uint8).reshape(self.height, self.width, c)
            return arr[..., ::-1] if self.encoding == "bgr8" else (arr[..., 0] if c == 1 else arr)
        import cv2

        arr = cv2.imdecode(np.frombuffer(self.data, np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise ValueError(f"cannot decode {self.encoding} image")
        if arr.shape[0] != self.height or arr.shape[1] != self.width:
            raise ValueError(f"{self.encoding} image is {arr.shape[1]}x{arr.shape[0]}, the message says {self.width}x{self.height}")
        return arr[..., ::-1] if arr.ndim == 3 else arr


class PanTiltCmd(Message):
    """Target of the stereo head's pan/tilt unit (rad; tilt positive = looking down)."""

    header: Header = Header()
    pan_rad: Finite = Field(ge=-3.2, le=3.2)
    tilt_rad: Finite = Field(ge=-1.6, le=1.6)
    speed_radps: Finite = Field(2.0, gt=0.0, le=10.0)
    lease_id: str = _lease_field()


class PanTiltState(Message):
    header: Header = Header()
    pan_rad: Finite
    tilt_rad: Finite
    moving: bool = False


class EStop(Message):
    """Latched stop of every actuator (``hw/estop``): ``engaged=True`` stops. It is *not* a
    release: ``engaged=False`` here is refused and counted (anyone may stop the robot; only the
    operator may let it go again, on the separate key ``hw/estop/release``, `EStopRelease`, which
    the access control can restrict to the operator identity). The latch survives sim resets and
    restarts (docs/architecture.md, "Reliability")."""

    header: Header = Header()
    engaged: bool = True
    reason: str = Field("", max_length=500)


class EStopRelease(Message):
    """The explicit release of a latched estop, on ``hw/estop/release`` only. Commands sent
    during the latch were discarded, so nothing moves until a new command arrives."""

    header: Header = Header()
    operator: str = Field("", max_length=64, description="who releases it (for the log)")
    reason: str = Field("", max_length=500)


class EStopState(Message):
    """The estop latch (``hw/estop/state``, on change and 1 Hz): every service that moves the
    robot reads it and refuses motion with ``reason`` while it is engaged."""

    header: Header = Header()
    engaged: bool
    reason: str = ""


class LeaseRequest(Message):
    """Ask the hardware driver for one actuator (``hw/lease``). ``op``: ``acquire`` (granted
    when the actuator is free, its lease expired, or already held under the same ``holder``
    name: a restarted service takes its own lease back), ``renew`` (extends ``lease_id``),
    ``release``. A lease lasts ``ttl_s`` of robot time unless renewed; when it lapses the driver
    holds the actuator where it is (the base stops)."""

    header: Header = Header()
    actuator: Actuator
    op: Literal["acquire", "renew", "release"] = "acquire"
    holder: str = Field(max_length=64, description="who asks: the service's name (its liveliness token ends the lease)")
    lease_id: str = Field("", max_length=64)
    ttl_s: Finite = Field(2.0, gt=0.0, le=30.0)


class LeaseAlive(Message):
    """"I am alive" from a lease holder's process (``<ns>/<holder>/lease_alive``, 50 Hz of wall
    time from a thread of its own, not its event loop, while it holds a lease). A holder not heard
    from for the driver's ``lease_alive_timeout_s`` (a frozen or stopped process) has the motion of
    its position actuators paused where they are; heard again, they go on to their targets. The
    lease's TTL is unchanged (issue 14 item 3: a frozen owner's carriage ran on until its TTL)."""

    header: Header = Header()
    holder: str = Field(max_length=64)
    seq: int = Field(0, ge=0)


class LeaseReply(Message):
    """``granted`` with the ``lease_id`` to put on commands and its expiry (robot time), or the
    reason (``holder`` then names who has it)."""

    header: Header = Header()
    actuator: Actuator
    granted: bool
    lease_id: str = ""
    holder: str = ""
    expires_s: float = 0.0
    reason: str = ""
