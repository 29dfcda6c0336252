"""A fake robot for the executive's contract tests: one bus per needed service (its liveliness
token and heartbeat), action servers and queries that record the order they are called in and
answer with canned results, the estop state, odometry and the gripper status.

    async with FakeRobot(router, namespace) as robot:
        robot.block("navigation/fine")          # that action runs until cancelled
        robot.calls                             # ["navigation/coarse", "perception/scan", ...]
        await robot.kill("navigation")          # its token vanishes (the bus closes)
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
from typing import Any, Callable

from schemas.common import Header, Heartbeat, Pose2D
from schemas.hw import EStopState, Odometry
from schemas.interface import FaceNearReply
from schemas.manipulation import GripperStatus
from schemas.perception import ClassifyReply, GraspReply, PlaceReply, ScanResult
from schemas.specs import ALL_ACTIONS, INTERFACE_FACE_NEAR, PERCEPTION_FEATURES
from services.common.actions import ActionFailed, ActionServer
from services.common.bus import Bus

SERVICES = ("sim", "interface", "perception", "navigation", "manipulation")


def _scan_result(scan_id: str) -> ScanResult:
    import numpy as np

    from schemas.perception import PointCloud

    return ScanResult(scan_id=scan_id, preset="grasp", duration_s=1.0, lines=1,
                      cloud=PointCloud(points_m=np.zeros((0, 3), np.float32)),
                      range_image_m=np.zeros((1, 1), np.float32), beam_angles_rad=np.zeros(1, np.float32),
                      row_tilt_rad=np.zeros(1), row_carriage_height_m=np.zeros(1), odom_start=Pose2D(), odom_end=Pose2D())


class FakeRobot:
    def __init__(self, router: Any, namespace: str):
        self.router, self.ns = router, namespace
        self.buses: dict[str, Bus] = {}
        self.calls: list[str] = []
        self.goals: list[tuple[str, Any]] = []   # (title, goal) of every action, in order
        self.blocked: set[str] = set()
        self.cancelled: list[str] = []
        self.fail: dict[str, str] = {}
        self.results: dict[str, Callable[[Any], Any]] = {}
        self.gripper = "empty"
        self.arm_stowed: bool | None = None  # GripperStatus.arm_stowed (None: not reported)
        self.linger: dict[str, float] = {}  # action -> seconds its clean-up takes once cancelled
        self.estop = False
        self.face = False
        self.surface = "table"
        self.fine_object_odom: tuple[float, float] | None = (1.0, 0.0)
        self.nothing_segmented = False   # the grasp feature: a flat surface, no object near the click
        self._tasks: list[asyncio.Task] = []
        self._servers: list[ActionServer] = []
        self.hung: set[str] = set()

    async def __aenter__(self) -> "FakeRobot":
        for name in SERVICES:
            await self._start(name)
        self._tasks.append(asyncio.ensure_future(self._streams()))
        return self

    async def __aexit__(self, *exc: Any) -> None:
        for t in self._tasks:
            t.cancel()
        for s in self._servers:
            with contextlib.suppress(Exception):
                await s.close()
        for b in self.buses.values():
            with contextlib.suppress(Exception):
                await b.close()

    async def _start(self, name: str) -> None:
        bus = Bus(self.router.options(self.ns), name=f"fake-{name}")
        await bus.open()
        bus.declare_token(bus.keys.live(name))
        self.buses[name] = bus
        for spec in ALL_ACTIONS:
            if spec.service == name:
                self._servers.append(ActionServer(bus, spec, self._handler(spec)))
        if name == "perception":
            for fname in ("classify", "grasp", "place"):
                bus.answer(PERCEPTION_FEATURES[fname], self._feature(fname))
        if name == "interface":
            bus.answer(INTERFACE_FACE_NEAR, self._face)

    async def kill(self, name: str) -> None:
        """The service's process is gone: its token vanishes, its servers with it."""
        bus = self.buses.pop(name)
        self._servers = [s for s in self._servers if s.bus is not bus]
        await bus.close()

    async def revive(self, name: str) -> None:
        await self._start(name)

    # -- canned behaviour ----------------------------------------------------------------------
    def _handler(self, spec: Any) -> Callable:
        title = spec.title

        async def handle(goal: Any, ctx: Any) -> Any:
            self.calls.append(title)
            self.goals.append((title, goal))
            try:
                if title in self.blocked:
                    while True:
                        await asyncio.sleep(0.05)
            except asyncio.CancelledError:
                self.cancelled.append(title)
                if title in self.linger:  # e.g. its own child's cancel cannot reach a hung service
                    await asyncio.sleep(self.linger[title])
                raise
            if title in self.fail:
                raise ActionFailed(self.fail[title])
            if title in self.results:
                return self.results[title](goal)
            return self._default(spec, goal)

        return handle

    def _default(self, spec: Any, goal: Any) -> Any:
        R = spec.Result
        t = spec.title
        if t == "perception/scan":
            return _scan_result(f"scan{len(self.calls)}")
        if t == "navigation/fine":
            return R(outcome="reached", click_odom_m=goal.click_m, used_object=self.fine_object_odom is not None,
                     target_odom_m=self.fine_object_odom or (0.0, 0.0), in_workspace=True)
        if t in ("navigation/coarse",):
            return R(outcome="reached", click_odom_m=goal.click_m)
        if t == "navigation/medium":
            return R(outcome="reached", click_odom_m=goal.click_m, surface_height_m=0.72)
        if t == "navigation/drive_to":
            return R(outcome="reached")
        if spec.service == "navigation":
            return R(outcome="reached")
        if t == "manipulation/grasp":
            self.gripper = "holding"
            return R(outcome="succeeded", holding=True)
        if t in ("manipulation/place", "manipulation/deliver"):
            self.gripper = "empty"
            return R(outcome="succeeded", holding=False)
        if t == "manipulation/stow":
            self.arm_stowed = True
        return R(outcome="succeeded", holding=self.gripper == "holding")

    def _feature(self, name: str) -> Callable:
        def answer(req: Any) -> Any:
            self.calls.append(f"perception/{name}")
            if name == "classify":
                return ClassifyReply(scan_id=req.scan_id, surface=self.surface, max_jump_m=0.5, jump_row=3)
            if name == "grasp" and self.nothing_segmented:
                return GraspReply(scan_id=req.scan_id, ok=False, reason="no object segmented near the click",
                                  surface_height_m=0.72, flat=True, flat_fraction=0.0, n_objects=0)
            if name == "grasp":
                return GraspReply(scan_id=req.scan_id, ok=True, surface_height_m=0.72, flat=True, flat_fraction=1.0,
                                  overhead_clear=True, rule="centroid", grasp_m=(0.5, 0.0, 0.74), finger_yaw_rad=0.1,
                                  n_objects=1)
            return PlaceReply(scan_id=req.scan_id, ok=True, surface_height_m=0.72, target_xy_m=(0.5, 0.0), moved=False,
                              flat=True, overhead_clear=True)
        return answer

    def _face(self, req: Any) -> FaceNearReply:
        self.calls.append("interface/face_near")
        if self.face:
            return FaceNearReply(found=True, face_m=(1.5, 0.2, 1.15), horizontal_distance_m=0.2)
        return FaceNearReply(found=False, reason="no face")

    # -- streams ---------------------------------------------------------------------------------
    async def _streams(self) -> None:
        i = 0
        while True:
            now = time.time()
            for name, bus in list(self.buses.items()):
                if bus.session is None or name in self.hung:
                    continue
                with contextlib.suppress(Exception):
                    if i % 10 == 0:
                        bus.publish(bus.keys.heartbeat(name), Heartbeat(header=Header(stamp_s=now), service=name,
                                                                        pid=os.getpid()))
                    if name == "sim":
                        bus.publish(bus.keys.base_odom, Odometry(header=Header(stamp_s=now, frame="odom"), pose=Pose2D()))
                        if i % 10 == 0:
                            bus.publish(bus.keys.estop_state, EStopState(header=Header(stamp_s=now), engaged=self.estop))
                    if name == "manipulation" and i % 4 == 0:
                        bus.publish(bus.keys.service("manipulation", "gripper"),
                                    GripperStatus(header=Header(stamp_s=now), state=self.gripper,
                                                  arm_stowed=self.arm_stowed))
            i += 1
            await asyncio.sleep(0.05)
