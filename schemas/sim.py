"""Sim-only messages, under ``<ns>/sim/``. ``truth/**`` is for the evaluation harness and tests
only: no service may subscribe to it (tests/unit/test_no_truth.py enforces it)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from annotated_types import Ge, Le
from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Pose2D, Pose3D, Struct, Vec3


class Clock(Message):
    """Simulated time, published by the sim; every service's `Clock` follows it."""

    sim_time_s: Finite = Field(ge=0.0)
    real_time_factor: Finite = 1.0
    camera_frames_skipped: int = Field(0, ge=0, description=(
        "camera turns the sim skipped since it started (a camera's last frame still rendering: with "
        "camera_lockstep only after its wait bound); frames lost on the bus are not counted here"))


class ResetRequest(Message):
    """Load a scenario (a name under services/sim/scenarios/ or a path); ``seed`` overrides the
    scenario's own."""

    scenario: str
    seed: int | None = None


class LaserPointerCmd(Message):
    """The simulated user's laser pointer: on/off, aimed at a point in ``world`` from the user's
    position. ``jitter_m`` overrides the scenario's hand jitter when given."""

    header: Header = Header(frame="world")
    on: bool
    target_world_m: Vec3 = (0.0, 0.0, 0.0)
    jitter_m: Finite | None = Field(None, ge=0.0, le=0.5)


class ObjectTruth(Struct):
    name: str
    category: str = ""
    pose: Pose3D


class ContactTruth(Struct):
    """A contact of a finger pad with something (the object's body name, the normal force, and
    where it is in the world frame)."""

    finger: str
    geom: str
    body: str
    normal_force_n: float
    position_m: tuple[float, float, float] | None = None   # world frame


class Truth(Message):
    """Ground truth in ``world``: the robot's planar pose, every object's pose, finger contacts,
    the laser spot. For the evaluation harness and tests only."""

    header: Header = Header(frame="world")
    scenario: str = ""
    robot: Pose2D
    objects: list[ObjectTruth] = []
    gripper_contacts: list[ContactTruth] = []
    laser_spot_world_m: Vec3 | None = None
    finger_pads_world_m: list[Vec3] = Field([], description="the left and the right finger pad's centre (world), for the "
                                             "evaluation harness: where the arm put the fingers")

    def world_to_base(self, p_world) -> np.ndarray:
        """A world point (m) in the robot's ``base`` frame at this instant (truth, not odometry)."""
        r = self.robot
        d = np.asarray(p_world[:2], float) - (r.x_m, r.y_m)
        c, s = math.cos(r.theta_rad), math.sin(r.theta_rad)
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], float(p_world[2])])


BoxLength = Annotated[Finite, Ge(0.005), Le(2.0)]


class SpawnBoxRequest(Message):
    """Sim only (the evaluation harness and tests): drop a box of ``size_m`` (full lengths along
    its x, y, z) onto the floor at (``x_m``, ``y_m``) with yaw ``yaw_rad``, while the sim runs.
    ``frame`` ``world``, or ``base``: relative to the robot's true pose at that instant (a box
    "in front of the moving robot")."""

    size_m: tuple[BoxLength, BoxLength, BoxLength] = Field((0.10, 0.10, 0.10), description="full box lengths, m (each 0.005-2.0)")
    x_m: Finite = 0.0
    y_m: Finite = 0.0
    yaw_rad: Finite = 0.0
    frame: Literal["world", "base"] = "world"
    clear: bool = Field(False, description="remove every pop-up box first")
    clear_only: bool = Field(False, description="only remove every pop-up box (size and pose unused)")


class SpawnBoxReply(Message):
    """Where the box stands (``world``, its centre on the floor plane at half its height) and
    the sim time it appeared."""

    name: str
    pose_world: Pose2D
    size_m: tuple[Finite, Finite, Finite]
    sim_time_s: float


class SnapshotRequest(Message):
    """Ask the sim to write PNGs of the chase camera and the robot's cameras into ``out_dir``."""

    out_dir: str = "runs/snapshots"
    cameras: list[str] = ["chase", "omni", "stereo_left", "stereo_right", "hand"]


class SnapshotReply(Message):
    paths: list[str]
    sim_time_s: float
