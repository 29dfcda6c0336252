"""Sim-only messages, under ``<ns>/sim/``. ``truth/**`` is for the evaluation harness and tests
only: no service may subscribe to it (tests/unit/test_no_truth.py enforces it)."""

from __future__ import annotations

from pydantic import Field

from schemas.codec import Message
from schemas.common import Finite, Header, Pose3D, Struct, Vec3


class Clock(Message):
    """Simulated time, published by the sim; every service's `Clock` follows it."""

    sim_time_s: Finite = Field(ge=0.0)
    real_time_factor: Finite = 1.0


class ResetRequest(Message):
    """Load a scenario (a name under services/sim/scenarios/ or a path) with a seed."""

    scenario: str
    seed: int = 0


class LaserPointerCmd(Message):
    """The simulated user's laser pointer: on/off, aimed at a point in ``world`` from the user's
    position. ``jitter_m`` overrides the scenario's hand jitter when given."""

    header: Header = Header(frame="world")
    on: bool
    target_world_m: Vec3 = (0.0, 0.0, 0.0)
    jitter_m: Finite | None = Field(None, ge=0.0, le=0.5)


class ObjectTruth(Struct):
    name: str
    category: str
    pose: Pose3D


class Truth(Message):
    """Ground truth: robot pose and every object's pose in ``world``, gripper contacts."""

    header: Header = Header(frame="world")
    robot: Pose3D
    objects: list[ObjectTruth] = []
    gripper_contacts: list[str] = []
    laser_spot_world_m: Vec3 | None = None
    scenario: str = ""
