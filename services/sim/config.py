"""The sim service's config: which world, how fast, and the publishing rates of DESIGN.md sec 5."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.sim.world import SimConfig


class Rates(BaseModel):
    """Publishing rates in Hz of *sim* time (at speed 20 the wall rate is 20x)."""

    model_config = ConfigDict(extra="forbid")
    clock_hz: float = Field(100.0, gt=0)
    odom_hz: float = Field(50.0, gt=0)
    joints_hz: float = Field(50.0, gt=0, description="zenither, tilt, arm, gripper, pan/tilt states")
    wrench_hz: float = Field(100.0, gt=0, description="finger and force-plate wrenches, palm IR")
    camera_hz: float = Field(10.0, gt=0, description="per subscribed camera")
    truth_hz: float = Field(10.0, gt=0)


class SimServiceConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scenario: str = Field("phone_on_table", description="a name under services/sim/scenarios/ or a path")
    seed: int | None = Field(None, description="overrides the scenario's seed")
    speed: float | Literal["max"] = Field(1.0, description="real-time factor: 1 = wall time, 'max' = as fast as the CPU allows")
    rates: Rates = Rates()
    cameras: list[str] = Field(["omni", "omni_left", "omni_right", "stereo_left", "stereo_right", "hand"],
                               description="cameras offered on hw/cam/<name>/image (each rendered only while subscribed): "
                               "the omni camera's front and side views (240 deg, 002 sec 4.1), the stereo pair, the hand's")
    camera_encoding: Literal["rgb8", "jpeg", "png"] = "rgb8"
    max_chunk_s: float = Field(0.01, gt=0, description="longest physics chunk between two looks at the bus")
    renderers_at_start: bool = Field(False, description=(
        "make the cameras' renderers (one per image size) before the physics starts and at each reset, instead of at "
        "each size's first frame: MuJoCo holds the GIL while it makes one (~0.25 s idle, seconds under load), which "
        "stalls the physics once per size per world; costs that time at every start even if no camera is used"))
    camera_lockstep: bool = Field(True, description=(
        "cameras keep their rate in robot time: at a camera's next frame time, if its last frame is still rendering "
        "(in the render thread), the physics waits for it (pipelined: a frame renders while the physics runs to the "
        "next one), so a slow render slows the sim instead of delaying frames by seconds of robot time (at speed "
        "'max' the physics outran the renders: a first frame arrived 2 robot s late); off: the camera skips its "
        "turn (counted) and the physics keeps its pace"))
    camera_lockstep_wait_s: float = Field(10.0, gt=0, description=(
        "wall seconds the physics waits for a camera's last frame (lockstep) before it skips the turn (counted): "
        "a hung render thread does not stop the clock"))
    lease_alive_timeout_s: float = Field(0.1, gt=0, description=(
        "wall seconds without a lease holder's `LeaseAlive` beat (50 Hz from a thread of its own) after which the "
        "motion of its zenither, tilt, arm and pan/tilt is paused where they are, until it is heard again; its lease "
        "TTL is unchanged (not from the papers: 5 missed beats; a frozen owner's carriage ran on for its 2 s TTL)"))
    engine: SimConfig = SimConfig()
    state_dir: str = Field("", description="where the clock promise and the estop latch survive a restart "
                           "(default: the supervisor's run folder, $ELLE_RUN_DIR; neither: this stack's private folder "
                           "in the temp folder, <tmp>/elle-<uid>/state/<namespace>-<router hash>, "
                           "services.common.state_dir)")
    snapshot_dirs: list[str] = Field(["runs"], description=(
        "folders `sim/snapshot` may write into (relative to the repository), besides the stack's run folder "
        "($ELLE_RUN_DIR); any other out_dir is refused with a reason"))
    scenario_dirs: list[str] = Field([], description=(
        "folders `sim/reset` may load a scenario file from, besides services/sim/scenarios (names are looked up "
        "there); any other path is refused with a reason"))
