"""The manipulation service: the arm, the gripper and (while grasping or placing) the carriage.

It holds no lease between actions: each action takes the arm and gripper (and the zenither when
it moves the carriage) for its duration, so perception can take the zenither for a scan between
them. Actions (`behaviours.py`): ``manipulation/action/grasp`` (001 sec 4.4.1), ``place`` (001
sec 4.5), ``stow``, ``deliver`` (003 sec IV-B), ``touch`` (003 sec IV-A); one at a time (a goal
while another runs is refused with the running one's name). The collision monitor (001 sec
4.6.3, `monitor.py`) runs on every finger and force-plate sample during an action's motions;
a stop goes out on ``manipulation/monitor``. ``manipulation/gripper`` (`GripperStatus`): holding
/ empty from the finger forces and the aperture at 5 Hz and on change.

    python -m services.manipulation --set grasp.palm_ir_follow_m=0.0
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import numpy as np

from schemas.manipulation import ArmMonitorEvent, GripperStatus
from schemas.specs import MANIP_DELIVER, MANIP_GRASP, MANIP_PLACE, MANIP_STOW, MANIP_CARRY, MANIP_TOUCH

from services.common.actions import ActionServer
from services.common.robot import RobotDescription
from services.common.service import Service
from services.manipulation.arm import ArmIO, ArmSession
from services.manipulation.behaviours import Behaviours
from services.manipulation.config import ManipulationConfig
from services.manipulation.gripper_state import GripperVerdict, GripperWatcher
from services.manipulation.io import IO
from services.manipulation.monitor import CollisionMonitor, FingerJumpMonitor, ForcePlateMonitor, ForcePlateTable

REPO = Path(__file__).resolve().parents[2]


def table_path(cfg: ManipulationConfig) -> Path:
    p = Path(cfg.monitor.table_path)
    return p if p.is_absolute() else REPO / p


class ManipulationService(Service):
    name = "manipulation"
    IO = IO
    Config = ManipulationConfig

    async def setup(self) -> None:
        cfg: ManipulationConfig = self.config
        self.robot = RobotDescription.default()
        self.session: ArmSession | None = None
        # the held object's centre from the grasp point, fingers' frame (grasp.held_offset_in_fingers), when known
        self.held_offset_fingers_m: np.ndarray | None = None
        self.busy = ""
        self.trace: list | None = [] if os.environ.get("ELLE_MANIP_TRACE") else None
        g = cfg.gripper
        self.watcher = GripperWatcher(g.window, holding_force_n=g.holding_force_n, min_aperture_m=cfg.grasp.min_aperture_m,
                                      max_aperture_m=self.robot.gripper.max_aperture_m, closed_margin_m=g.closed_margin_m,
                                      open_fraction=g.open_fraction)
        self.io = ArmIO(self.bus, self.clock, cfg, self.robot, self.log, self._on_fingers, self._on_plate)
        self.pub_status = self.bus.publisher(self.keys.service("manipulation", "gripper"), GripperStatus)
        self.pub_monitor = self.bus.publisher(self.keys.service("manipulation", "monitor"), ArmMonitorEvent)
        self.table = self._load_table()
        self.behaviours = b = Behaviours(self)
        self.servers = [ActionServer(self.bus, spec, fn, clock=self.clock) for spec, fn in (
            (MANIP_GRASP, b.grasp), (MANIP_PLACE, b.place), (MANIP_STOW, b.stow), (MANIP_CARRY, b.carry),
            (MANIP_DELIVER, b.deliver), (MANIP_TOUCH, b.touch))]
        self._last_status: tuple | None = None
        self.spawn(self._status_loop(), name="gripper_status")

    def _load_table(self) -> ForcePlateTable | None:
        p = table_path(self.config)
        try:
            t = ForcePlateTable.load(p)
        except (OSError, ValueError, KeyError) as exc:
            self.set_degraded("collision_table", f"no force-plate collision table at {p} ({exc}): only the fingers "
                                                 "watch for collisions; run `elle manip calibrate`")
            self.log.warning("no force-plate collision table at %s: %s", p, exc)
            return None
        self.log.info("force-plate collision table: %d configurations from %s", len(t), p)
        return t

    def make_monitor(self) -> CollisionMonitor:
        m = self.config.monitor
        plate = None if self.table is None else ForcePlateMonitor(self.table, m.forceplate_force_n, m.forceplate_torque_nm,
                                                                  m.tare, m.smoothing, m.neighbours)
        return CollisionMonitor(FingerJumpMonitor(m.finger_jump_n, m.smoothing, m.finger_signal,
                                                  self.config.gripper.holding_force_n), plate)

    def publish_monitor_event(self, ev: ArmMonitorEvent) -> None:
        self.pub_monitor.put(ev)

    # -- sensors --------------------------------------------------------------------------------------
    def _on_fingers(self, msg) -> None:
        self.watcher.add_fingers(msg.left.force_n, msg.right.force_n)
        if self.session is not None:
            self.session.on_fingers(msg)

    def _on_plate(self, msg) -> None:
        if self.session is not None:
            self.session.on_plate(msg)

    # -- the gripper state (003 sec III's Free_To_Grasp / Object_In_Gripper) ---------------------------
    def gripper_verdict(self) -> GripperVerdict:
        g = self.io.gripper.latest if self.io.gripper.is_fresh() else None
        if not self.io.fingers.is_fresh():
            return GripperVerdict("unknown", 0.0, 0.0, g.aperture_m if g else 0.0, "the finger wrenches are stale")
        return self.watcher.verdict(None if g is None else g.aperture_m)

    def holding(self) -> bool:
        return self.gripper_verdict().state == "holding"

    @contextlib.contextmanager
    def running(self, action: str):
        self.busy = action
        self._publish_status(force=True)
        try:
            yield
        finally:
            self.busy = ""
            self._publish_status(force=True)

    def arm_stowed(self) -> bool | None:
        """The arm in its driving pose (from a fresh joint state); None when there is none."""
        if not self.io.arm.is_fresh():
            return None
        q = np.asarray(self.io.arm.latest.positions_rad, float)
        m = self.config.motion
        return bool(np.max(np.abs(q - np.asarray(m.stow_q_rad, float))) <= m.stowed_tolerance_rad)

    def _publish_status(self, force: bool = False) -> None:
        v = self.gripper_verdict()
        stowed = self.arm_stowed()
        key = (v.state, self.busy, stowed)
        if not force and key == self._last_status:
            return
        self._last_status = key
        self.pub_status.put(GripperStatus(header=self.header("base"), state=v.state, aperture_m=v.aperture_m,
                                          left_force_n=v.left_n, right_force_n=v.right_n, reason=v.reason,
                                          busy=bool(self.busy), action=self.busy, arm_stowed=stowed))

    async def _status_loop(self) -> None:
        period = 1.0 / self.config.gripper.rate_hz
        n_fast = 10  # on change: checked 10x per period
        i = 0
        while True:
            self._publish_status(force=(i % n_fast == 0))
            i += 1
            await self.clock.sleep(period / n_fast)

    async def teardown(self) -> None:
        if self.trace is not None:
            Path(os.environ["ELLE_MANIP_TRACE"]).write_text(json.dumps(self.trace))
        for s in self.servers:
            await s.close()
