"""Types shared by many messages: the header, geometry, wrenches, heartbeats.

Geometry is in SI units, frames named by the header: ``base`` (on the floor midway between the
drive wheels, x forward, y left, z up), ``odom`` (integrated wheel odometry), ``world`` (sim and
evaluation only), or a sensor frame.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from schemas.codec import Message, NDArray

FRAMES = ("base", "odom", "world")
"""The robot frames every geometric message may name (sensor frames add their own)."""


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be finite")
    return v


def _printable(v: str) -> str:
    if any(ord(c) < 32 or ord(c) == 127 for c in v):
        raise ValueError("must not contain control characters (newlines, escapes)")
    return v


Printable = Annotated[str, AfterValidator(_printable)]
"""A string with no control characters: ids and reasons that end up in log lines and UIs."""


Finite = Annotated[float, AfterValidator(_finite)]
"""A float that is not NaN or infinite."""

Vec3 = tuple[Finite, Finite, Finite]
"""(x, y, z) in metres unless the field name says otherwise."""

MAX_TRANSLATION_M = 1.0e4
"""No transform in this robot's world moves a frame farther than this (10 km)."""
RIGID_TOLERANCE = 1e-3
"""How far a transform's rotation block may be from orthonormal (R^T R = I, det R = 1)."""


def _rigid(T: np.ndarray) -> None:
    """A homogeneous rigid transform: finite, bottom row (0, 0, 0, 1), orthonormal rotation with
    det +1, translation within `MAX_TRANSLATION_M`. Anything else (NaN, zeros, 1e300) is refused
    where it is decoded, so no handler inverts a singular matrix."""
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=RIGID_TOLERANCE):
        raise ValueError("a transform's bottom row must be (0, 0, 0, 1)")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=RIGID_TOLERANCE) or abs(np.linalg.det(R) - 1.0) > RIGID_TOLERANCE:
        raise ValueError("a transform's rotation must be orthonormal with determinant +1")
    if float(np.max(np.abs(T[:3, 3]))) > MAX_TRANSLATION_M:
        raise ValueError(f"a transform's translation must be within {MAX_TRANSLATION_M:g} m")


Transform4 = Annotated[np.ndarray, NDArray("float64", (4, 4), finite=True, check=_rigid)]
"""Homogeneous 4x4 rigid transform, ``T_a_in_b`` maps points in frame a to frame b (validated:
finite, orthonormal rotation, bounded translation)."""


class Struct(BaseModel):
    """A nested (non-top-level) part of a message."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)


class Header(Struct):
    """Every message's stamp (seconds on the robot clock: sim time in sim, wall time on hardware)
    and the frame its geometry is expressed in (empty when it has none)."""

    stamp_s: Finite = 0.0
    frame: str = ""


class Pose2D(Struct):
    """Planar pose: position (m) and heading (rad, counter-clockwise from x) in a named frame."""

    x_m: Finite = 0.0
    y_m: Finite = 0.0
    theta_rad: Finite = 0.0


class Pose3D(Struct):
    """Position (m) and orientation as a unit quaternion (w, x, y, z)."""

    position_m: Vec3 = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[Finite, Finite, Finite, Finite] = (1.0, 0.0, 0.0, 0.0)


class Wrench(Struct):
    """Force (N) and torque (N m) in the sensor's frame."""

    force_n: Vec3 = (0.0, 0.0, 0.0)
    torque_nm: Vec3 = (0.0, 0.0, 0.0)


class Heartbeat(Message):
    """Published ~2 Hz by every service on ``<ns>/<service>/heartbeat``: a liveliness token survives a
    hung Python loop, a heartbeat does not. ``state`` is the lifecycle state: starting, running,
    degraded (running, but something it needs is missing: ``reasons``), stopping."""

    header: Header = Header()
    service: str
    pid: int
    state: Literal["starting", "running", "degraded", "stopping"] = "running"
    reasons: list[str] = Field(default_factory=list, description="why degraded (stale inputs, lost leases, ...)")
    stale_inputs: list[str] = Field(default_factory=list, description="keys of bounded inputs older than their bound")
    uptime_s: float = 0.0
    loop_lag_ms: float = 0.0
    msgs_in: int = 0
    msgs_out: int = 0
    dropped: int = 0
    refused: int = Field(0, description="queries refused by admission control and puts refused as too large")
    decode_errors: int = 0
    errors: int = Field(0, description="per-message handler failures (counted, logged, never fatal)")
    link_losses: int = Field(0, description="links to the router closed under this process (whatever was in flight "
                             "on them is lost; Zenoh makes them again): e.g. this process not scheduled for 5 s")
    last_error: str = Field("", description="the last of them, for a person")


class ErrorReply(Message):
    """The answer of a queryable to a request it cannot serve; ``reason`` is for a person."""

    reason: str
    request_schema: str = ""


class Ack(Message):
    """A plain yes/no answer with a readable reason."""

    ok: bool
    reason: str = ""


class Empty(Message):
    """A request with no parameters."""


__all__ = [
    "FRAMES", "Finite", "Printable", "Vec3", "Transform4", "Struct", "Header", "Pose2D", "Pose3D", "Wrench",
    "Heartbeat", "ErrorReply", "Ack", "Empty", "Field",
]
