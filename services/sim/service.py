"""The sim service: `SimWorld` behind the hardware interface of DESIGN.md section 5.

It steps MuJoCo in short chunks, publishes every sensor at its rate in *sim* time, paces sim time
to the wall clock at ``speed`` (or runs as fast as it can with ``speed = "max"``), publishes the
clock, and applies commands as they arrive (the base watchdog stops a stale ``cmd_vel``;
``estop`` latches). Cameras are rendered only while someone subscribes to them (Zenoh matching
status), and never on the physics loop: it copies the state a frame needs at the step it is due
and a render thread with its own GL contexts renders it (services/sim/render.py), pipelined: a
frame renders while the physics runs on to the next. At a camera's next frame time with its last
frame still rendering, the physics waits for it (``camera_lockstep``, the default: every camera
keeps its rate in robot time, and a slow render slows the sim) or, with lockstep off, the camera
skips its turn (counted) and the physics keeps its pace. Sim-only keys: ``sim/clock``, ``sim/reset`` (query), ``sim/laser_pointer``,
``sim/snapshot`` (query) and ``sim/truth/state`` (for the evaluation harness and tests only).

    MUJOCO_GL=egl python -m services.sim --set scenario=phone_on_table --set speed=max
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import time
from pathlib import Path

import cv2
import numpy as np

from schemas.common import Ack, Header, Pose2D, Pose3D, Wrench
from schemas.hw import (
    ArmCmd,
    ArmState,
    BaseCmdVel,
    CameraIntrinsics,
    EStop,
    EStopRelease,
    EStopState,
    FingerWrenches,
    ForcePlateWrench,
    GripperCmd,
    GripperState,
    Image,
    LaserScan,
    LeaseAlive,
    Odometry,
    PalmIR,
    PanTiltCmd,
    PanTiltState,
    TiltCmd,
    TiltState,
    ZenitherCmd,
    ZenitherState,
)
from schemas.sim import (
    Clock, ContactTruth, LaserPointerCmd, ObjectTruth, ResetRequest, SnapshotReply, SnapshotRequest, SpawnBoxReply,
    SpawnBoxRequest, Truth,
)

from schemas.specs import HW_LEASE, SIM_RESET, SIM_SNAPSHOT, SIM_SPAWN

from services.common.aio import within
from services.common.bus import Fifo, Latest, RequestError
from services.common.lease import LeaseTable
from services.common.service import Service
from services.common.state_dir import resolve_state_dir
from services.sim.config import SimServiceConfig
from services.sim.render import RenderThread
from services.sim.scenario import load as load_scenario
from services.sim.world import SimWorld
from services.sim.io import IO

REPO = Path(__file__).resolve().parents[2]
CLOCK_FILE = "sim_clock.json"
"""In the run folder: ``{"promise_s": t}``, sim time has not passed t; a restarted sim starts there."""
ESTOP_FILE = "estop_latched.json"
"""In the run folder while the estop is latched: ``{"reason": ...}``; a restarted sim engages it again."""
CLOCK_PROMISE_S = 2.0
CLOCK_PROMISE_MARGIN_S = 0.5
"""The clock promise is renewed this long (sim time) before it is reached: about one small file
write per 1.5 s of sim time."""
SNAPSHOTS_QUEUED = 2


def confined_snapshot_dir(out_dir: str, snapshot_dirs: list[str]) -> Path:
    """Where a snapshot may go: inside the run folder ($ELLE_RUN_DIR) or a configured folder
    (relative ones against the repository, like ``out_dir``); ValueError with a reason if not."""
    import os

    from services.common.security import confine

    roots = [REPO / d for d in snapshot_dirs] + ([Path(os.environ["ELLE_RUN_DIR"])] if os.environ.get("ELLE_RUN_DIR") else [])
    return confine(out_dir, roots, base=REPO, what="snapshot folder")


def confined_scenario(scenario: str, scenario_dirs: list[str]) -> str | Path:
    """A scenario name (looked up in services/sim/scenarios), or a .toml path inside that folder
    or a configured one; ValueError with a reason if not."""
    from services.common.security import confine
    from services.sim.scenario import SCENARIO_DIR

    if not Path(scenario).suffix:
        return scenario
    return confine(scenario, [SCENARIO_DIR] + [REPO / d for d in scenario_dirs], base=REPO, what="scenario file")


class _Every:
    """A periodic schedule in sim time."""

    def __init__(self, hz: float, t0: float):
        self.period = 1.0 / hz
        self.next = t0

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next += self.period
            if self.next <= t:  # fell behind (e.g. after a reset): skip, do not burst
                self.next = t + self.period
            return True
        return False


class SimService(Service):
    """EL-E's simulated hardware (MuJoCo)."""

    name = "sim"
    IO = IO
    Config = SimServiceConfig
    stop_timeout_s = 2.0

    async def setup(self) -> None:
        cfg: SimServiceConfig = self.config
        self.world = SimWorld(load_scenario(cfg.scenario), cfg=cfg.engine)
        if cfg.seed is not None:
            self.world.reset(seed=cfg.seed)
        # what outlives this process (a restart): the clock it promised and the estop latch
        opts = self.bus_options
        self.state_dir = resolve_state_dir(cfg.state_dir, opts.namespace, opts.connect + opts.listen)
        self.estop_reason = ""
        self._clock_promise_s = 0.0
        resumed = self._load_persisted()
        self.world.d.time = resumed
        self.log.info("scenario %s (seed %d), speed %s", self.world.scenario.name, self.world.scenario.seed, cfg.speed)
        k, bus = self.keys, self.bus
        self.pub_clock = bus.publisher(k.sim_clock, Clock, lane="control")
        self.pub_odom = bus.publisher(k.base_odom, Odometry, lane="control")
        self.pub_zen = bus.publisher(k.zenither_state, ZenitherState, lane="control")
        self.pub_tilt = bus.publisher(k.tilt_state, TiltState, lane="control")
        self.pub_arm = bus.publisher(k.arm_state, ArmState, lane="control")
        self.pub_grip = bus.publisher(k.gripper_state, GripperState, lane="control")
        self.pub_pt = bus.publisher(k.pantilt_state, PanTiltState, lane="control")
        self.pub_fingers = bus.publisher(k.fingers_wrench, FingerWrenches, lane="control")
        self.pub_plate = bus.publisher(k.forceplate_wrench, ForcePlateWrench, lane="control")
        self.pub_ir = bus.publisher(k.palm_ir, PalmIR, lane="control")
        self.pub_laser = bus.publisher(k.laser_scan, LaserScan)
        self.pub_estop = bus.publisher(k.estop_state, EStopState, lane="safety")
        self.pub_truth = bus.publisher(k.sim_truth("state"), Truth)
        self.pub_cams = {name: bus.publisher(k.camera_image(name), Image, lane="bulk") for name in cfg.cameras}
        # renders run in their own thread (its GL contexts); the loop only copies the state
        self.renders = RenderThread(self.world.rd, cfg.engine.cameras)
        self._cams_rendering: set[str] = set()
        self._cams_waiting: list[str] = []      # due while their last frame renders (camera_lockstep)
        self._frames_done = asyncio.Event()    # set when a camera's frame is back from the render thread
        self.frames_skipped = 0  # camera turns skipped: that camera's last frame was still rendering
        await self._prepare_renders()  # (renderers_at_start) before the physics starts: making one holds the GIL

        # one owner per actuator: a command counts only with the actuator's current lease
        self.leases = LeaseTable()
        self.estop_refused = 0
        self._refusal_log_at: dict[str, float] = {}
        w = self.world
        bus.subscribe(k.base_cmd_vel, BaseCmdVel, Latest(), self._leased("base", lambda m: w.set_base_cmd(m.linear_mps, m.angular_radps)))
        bus.subscribe(k.zenither_cmd, ZenitherCmd, Latest(), self._leased("zenither", lambda m: w.set_zenither_target(m.height_m)))
        bus.subscribe(k.tilt_cmd, TiltCmd, Latest(), self._leased("tilt", lambda m: w.set_tilt(m.angle_rad, m.speed_radps)))
        bus.subscribe(k.arm_cmd, ArmCmd, Latest(), self._leased("arm", lambda m: w.set_arm_targets(m.positions_rad, m.max_speed_radps, m.joint_speeds_radps)))
        bus.subscribe(k.gripper_cmd, GripperCmd, Latest(), self._leased("gripper", lambda m: w.set_gripper(m.aperture_m, m.effort_n)))
        bus.subscribe(k.pantilt_cmd, PanTiltCmd, Latest(), self._leased("pantilt", lambda m: w.set_pantilt(m.pan_rad, m.tilt_rad)))
        bus.subscribe(k.estop, EStop, Fifo(16), self._guard(self._on_estop))
        bus.subscribe(k.estop_release, EStopRelease, Fifo(16), self._guard(self._on_estop_release))
        self.estop_release_refused = 0
        self._snapshot_lock = asyncio.Lock()
        self._snapshots_waiting = 0
        bus.subscribe(k.sim_laser_pointer, LaserPointerCmd, Fifo(16), self._guard(self._on_pointer))
        self._alive_at: dict[str, float] = {}  # holder -> time.monotonic() of its last LeaseAlive
        self._pause_log: set[str] = set()
        self.pauses = 0  # times a holder went silent with motion paused
        bus.subscribe(k.lease_alive("*"), LeaseAlive, Fifo(256), self._on_lease_alive)
        bus.answer(HW_LEASE, self._on_lease)
        bus.watch_liveliness(k.live("*"), self._on_live)
        bus.answer(SIM_RESET, self._on_reset)
        bus.answer(SIM_SNAPSHOT, self._on_snapshot)
        bus.answer(SIM_SPAWN, self._on_spawn)
        self._schedules()
        self.rtf = 0.0
        self._physics = self.spawn(self._run(), name="physics")

    def _schedules(self) -> None:
        r, t = self.config.rates, self.world.time_s
        self.every = {
            "clock": _Every(r.clock_hz, t), "odom": _Every(r.odom_hz, t), "joints": _Every(r.joints_hz, t),
            "wrench": _Every(r.wrench_hz, t), "laser": _Every(self.world.rd.laser.line_rate_hz, t), "camera": _Every(r.camera_hz, t),
            "truth": _Every(r.truth_hz, t), "estop": _Every(1.0, t),
        }

    def _guard(self, fn):
        """Apply a command; an invalid one (the engine refuses it) is counted, not fatal."""

        def apply(msg) -> None:
            try:
                fn(msg)
            except ValueError as exc:
                self.errors += 1
                self.log.warning("refused command: %s", exc)

        return apply

    def _leased(self, actuator: str, fn):
        """Apply a command only if it carries the actuator's current lease; else drop it,
        count it and log the reason (once per actuator per 5 s)."""
        apply = self._guard(fn)

        def gated(msg) -> None:
            if self.world.estopped:  # discarded, never stored: nothing replays on release
                reason = f"{actuator} command refused: estop engaged"
                self.estop_refused += 1
            else:
                reason = self.leases.check(actuator, msg.lease_id, self.world.time_s, time.monotonic())
            if reason is None:
                apply(msg)
                return
            now = time.monotonic()
            if now - self._refusal_log_at.get(actuator, -1e9) >= 5.0:
                self._refusal_log_at[actuator] = now
                self.log.warning("%s (%d refused so far)", reason, self.leases.refused_commands[actuator])

        return gated

    async def _on_lease(self, req):
        rep = self.leases.request(req, self.world.time_s, time.monotonic())
        if rep.granted and req.holder in self._alive_at:
            # a granted request is the holder heard from: its beats' last time may be from a lease it let go of
            # long ago (every re-acquire after 0.1 s idle paused its actuators until its first new beat came in:
            # "not heard from for 3.99 s" at each of perception's scans)
            self._alive_at[req.holder] = time.monotonic()
        if req.op == "release" and rep.granted:
            self._hold(req.actuator)  # a released actuator stays where it is
        if rep.granted and req.op == "acquire":
            self.log.info("lease on %s granted to %s", req.actuator, req.holder)
        return rep

    def _on_lease_alive(self, msg: LeaseAlive) -> None:
        self._alive_at[msg.holder] = time.monotonic()

    PAUSABLE = ("zenither", "tilt", "arm", "pantilt")
    """Position actuators paused while their holder is silent (the base has its cmd_vel watchdog;
    the gripper keeps its grip: letting go of a held object is never the safe default)."""

    def _pause_silent_holders(self) -> None:
        """Pause the motion of the position actuators whose holder announced `LeaseAlive` beats
        and has not been heard from for ``lease_alive_timeout_s`` (a frozen process); go on when
        it is heard again."""
        now, limit = time.monotonic(), self.config.lease_alive_timeout_s
        paused, silent = set(), set()
        for actuator in self.PAUSABLE:
            h = self.leases.held.get(actuator)
            if h is None:
                continue
            seen = self._alive_at.get(h.holder)
            if seen is not None and now - seen > limit:
                paused.add(actuator)
                silent.add(h.holder)
        for holder in silent - self._pause_log:
            self.pauses += 1
            self.log.warning("lease holder %s not heard from for %.2f s: its %s paused where they are", holder,
                             now - self._alive_at[holder], "+".join(sorted(a for a in paused if self.leases.held[a].holder == holder)))
        for holder in self._pause_log - silent:
            self.log.info("lease holder %s heard again: its actuators go on", holder)
        self._pause_log = silent
        self.world.paused = frozenset(paused)

    def _hold(self, actuator: str) -> None:
        """Hold an actuator where it is (its owner released it or vanished)."""
        w = self.world
        if actuator in w.paused:  # its frozen owner's lease ended: stay at the paused set-point
            w.hold_setpoint(actuator)
            w.paused = w.paused - {actuator}
        elif actuator == "base":
            w.set_base_cmd(0.0, 0.0)
        elif actuator == "zenither":
            w.set_zenither_target(float(w.zenither_state().position[0]))
        elif actuator == "tilt":
            w.set_tilt(float(w.tilt_state().position[0]))
        elif actuator == "arm":
            w.set_arm_targets(w.arm_state().position)
        elif actuator == "pantilt":
            p = w.pantilt_state().position
            w.set_pantilt(float(p[0]), float(p[1]))
        # the gripper keeps its grip: letting go of a held object is never the safe default

    def _expire_leases(self) -> None:
        self._hold_all(self.leases.expire(self.world.time_s, time.monotonic()))

    def _hold_all(self, actuators: list[str]) -> None:
        for actuator in actuators:
            try:
                self._hold(actuator)
            except ValueError as exc:
                self.log.warning("cannot hold %s: %s", actuator, exc)

    def _on_live(self, key: str, alive: bool) -> None:
        """A lease holder's process is gone (its token vanished): its leases end now."""
        if not alive:
            self._hold_all(self.leases.revoke_holder(key.rsplit("/", 1)[-1]))

    # -- what survives a restart: the clock and the estop latch (files in the run folder) ----------
    def _state_file(self, name: str) -> Path | None:
        return self.state_dir / name if self.state_dir is not None else None

    def _write_state(self, name: str, data: dict | None) -> None:
        path = self._state_file(name)
        if path is None:
            return
        try:
            if data is None:
                path.unlink(missing_ok=True)
                return
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data))
            os.replace(tmp, path)  # atomic: a kill -9 leaves the old file or the new one
        except OSError as exc:
            self.log.error("cannot persist %s in %s: %s", name, self.state_dir, exc)

    def _load_persisted(self) -> float:
        """The sim time to start at (the last clock promise of a previous sim in this run folder:
        time never goes back for the clients) and the estop latch (engaged again if it was)."""
        t0 = 0.0
        for name in (CLOCK_FILE, ESTOP_FILE):
            path = self._state_file(name)
            if path is None or not path.exists():
                continue
            try:
                data = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                self.log.error("unreadable %s (%s)%s", path, exc, ": estop engaged to be safe" if name == ESTOP_FILE else "")
                data = {"reason": "unreadable estop latch file"} if name == ESTOP_FILE else None
            if data is None:
                continue
            if name == CLOCK_FILE:
                t0 = max(0.0, float(data.get("promise_s", 0.0)))
                self.log.info("resuming sim time at %.3f s (the previous sim's promise)", t0)
            else:
                self.world.estop()
                self.estop_reason = str(data.get("reason", ""))[:500] or "latched before a restart"
                self.log.warning("ESTOP still latched from before the restart: %s", self.estop_reason)
        self._clock_promise_s = t0
        return t0

    def _promise_clock(self) -> None:
        """Keep a promise in the run folder that sim time has not passed ``promise_s``; a
        restarted sim starts there, so no client ever sees time go back."""
        t = self.world.time_s
        if self.state_dir is not None and t >= self._clock_promise_s - CLOCK_PROMISE_MARGIN_S:
            self._clock_promise_s = t + CLOCK_PROMISE_S
            self._write_state(CLOCK_FILE, {"promise_s": self._clock_promise_s})

    # -- commands ---------------------------------------------------------------------------------
    def _on_estop(self, msg: EStop) -> None:
        if not msg.engaged:  # a release only on hw/estop/release (the operator's key)
            self.estop_release_refused += 1
            self.errors += 1
            self.log.warning("refused EStop(engaged=False) on hw/estop: release only with EStopRelease on hw/estop/release")
            return
        self.estop_reason = msg.reason or "(no reason given)"
        if not self.world.estopped:
            self.log.warning("ESTOP engaged: %s", self.estop_reason)
        self.world.estop()
        self._write_state(ESTOP_FILE, {"reason": self.estop_reason, "sim_time_s": self.world.time_s})
        self._publish_estop()

    def _on_estop_release(self, msg: EStopRelease) -> None:
        if self.world.estopped:
            self.log.warning("estop released by %s: %s", msg.operator or "(unnamed operator)", msg.reason or "(no reason given)")
        self.world.clear_estop()
        self.estop_reason = ""
        self._write_state(ESTOP_FILE, None)
        self._publish_estop()

    def _on_pointer(self, msg: LaserPointerCmd) -> None:
        self.world.set_laser_pointer(msg.on, msg.target_world_m if msg.on else None, jitter_m=msg.jitter_m)

    async def _on_reset(self, req: ResetRequest) -> Ack:
        try:
            scenario = load_scenario(confined_scenario(req.scenario, self.config.scenario_dirs))
        except (OSError, ValueError) as exc:
            raise RequestError(f"cannot load scenario {req.scenario!r}: {exc}") from None
        latched = self.world.estopped
        t_before = self.world.time_s
        self.world.reset(scenario, seed=req.seed)  # None: the scenario's own seed
        self.world.d.time = t_before  # a new world, the same clock: time never goes back
        if latched:  # a reset never releases the estop: only an explicit EStopRelease does
            self.world.estop()
        self.leases.held.clear()  # a new world: every owner must ask again
        self._schedules()
        await self._prepare_renders()  # (renderers_at_start) the new world's, with the reset's own stall
        self._wall0 = time.monotonic()
        self._sim0 = self.world.time_s
        seed = self.world.scenario.seed
        self.log.info("reset to scenario %s seed %d", scenario.name, seed)
        return Ack(ok=True, reason=f"loaded {scenario.name} (seed {seed})")

    async def _prepare_renders(self) -> None:
        """With ``renderers_at_start``: the renderers of this world's cameras (one per image size:
        two), made in the render thread before a frame is due. MuJoCo holds the GIL while it makes
        one (~0.25 s each idle, seconds under load), which stalls the physics thread when it is done
        at the first frame instead (``elle bench sim --render-only``: a 0.29 s clock gap idle, 1.6 s
        at load 15), once per size per world. A sim without a GL display still runs, without cameras."""
        if not (self.config.cameras and self.config.renderers_at_start):
            return
        t0 = time.monotonic()
        try:
            # a wall bound on purpose: GL setup, not robot behaviour
            n = await within(asyncio.wrap_future(self.renders.prepare(self.world.m, int(self.world.scenario.seed))), 120.0)
        except Exception as exc:
            self.count_error("renderers", exc)
            return
        self.log.info("%d renderers ready in %.2f s (render thread)", n, time.monotonic() - t0)

    async def _on_spawn(self, req: SpawnBoxRequest) -> SpawnBoxReply:
        """A pop-up box (sim only): in ``world``, or relative to the robot's true pose now."""
        x, y, yaw = req.x_m, req.y_m, req.yaw_rad
        if req.frame == "base":
            rx, ry, rth = self.world.robot_pose_world()
            c, s = math.cos(rth), math.sin(rth)
            x, y, yaw = rx + c * req.x_m - s * req.y_m, ry + s * req.x_m + c * req.y_m, rth + req.yaw_rad
        if req.clear or req.clear_only:
            self.world.clear_boxes()
        if req.clear_only:
            return SpawnBoxReply(name="", pose_world=Pose2D(), size_m=req.size_m, sim_time_s=self.world.time_s)
        try:
            name = self.world.spawn_box(req.size_m, x, y, yaw)
        except ValueError as exc:
            raise RequestError(f"cannot spawn the box: {exc}") from None
        self.log.info("spawned %s %s at (%.3f, %.3f, %.3f) in world", name, req.size_m, x, y, yaw)
        return SpawnBoxReply(name=name, pose_world=Pose2D(x_m=x, y_m=y, theta_rad=math.atan2(math.sin(yaw), math.cos(yaw))),
                             size_m=req.size_m, sim_time_s=self.world.time_s)

    async def _on_snapshot(self, req: SnapshotRequest) -> SnapshotReply:
        from services.sim.snapshot import write_snapshots

        try:
            out = confined_snapshot_dir(req.out_dir, self.config.snapshot_dirs)
        except ValueError as exc:
            raise RequestError(f"snapshot refused: {exc}") from None
        # admission: one snapshot renders at a time and one more may wait; beyond, refused (the
        # render thread is shared with the cameras: ten at once would starve their frames)
        if self._snapshots_waiting >= SNAPSHOTS_QUEUED:
            raise RequestError(f"snapshot refused: {self._snapshots_waiting} already queued (at most {SNAPSHOTS_QUEUED}); ask again later")
        self._snapshots_waiting += 1
        try:
            async with self._snapshot_lock:
                paths = await self._write_snapshots(out, tuple(req.cameras))
        finally:
            self._snapshots_waiting -= 1
        return SnapshotReply(paths=[str(p) for p in paths], sim_time_s=self.world.time_s)

    async def _write_snapshots(self, out: Path, cameras: tuple[str, ...]) -> list[Path]:
        """Copy the state at this step and render it in the render thread (the physics runs on
        meanwhile); encode and write the PNGs in a worker thread."""
        from services.sim.snapshot import write_png

        try:
            state = self.world.render_state(cameras)
        except (KeyError, ValueError) as exc:
            raise RequestError(f"snapshot failed: {exc}") from None
        try:
            frames = await asyncio.wrap_future(self.renders.submit(state, cameras, noise=False))
        except (KeyError, ValueError, RuntimeError) as exc:
            raise RequestError(f"snapshot failed: {exc}") from None
        paths = []
        for name, frame in zip(cameras, frames):
            path = out / f"{self.world.scenario.name}_{name}.png"
            try:
                await asyncio.to_thread(write_png, path, frame.rgb)
            except OSError as exc:
                raise RequestError(f"snapshot failed: {exc}") from None
            paths.append(path)
        return paths

    # -- the physics loop -------------------------------------------------------------------------
    async def _run(self) -> None:
        w, cfg = self.world, self.config
        speed = None if cfg.speed == "max" else float(cfg.speed)
        dt = w.m.opt.timestep
        self._wall0, self._sim0 = time.monotonic(), w.time_s
        rtf_wall, rtf_sim = time.monotonic(), w.time_s
        while True:
            t = w.time_s
            t_next = min(s.next for s in self.every.values())
            chunk = min(max(t_next - t, dt), cfg.max_chunk_s)
            w.step(max(1, int(round(chunk / dt))))
            if self.leases.held:
                self._expire_leases()
            if self.leases.held or self.world.paused:
                self._pause_silent_holders()
            self._promise_clock()
            self._publish_due()
            if self._cams_waiting:
                await self._lockstep_cameras()
            now = time.monotonic()
            if now - rtf_wall >= 1.0:
                self.rtf = (w.time_s - rtf_sim) / (now - rtf_wall)
                rtf_wall, rtf_sim = now, w.time_s
            if speed is not None:
                ahead = (w.time_s - self._sim0) / speed - (now - self._wall0)
                if ahead > 0:
                    await asyncio.sleep(ahead)  # wall time on purpose: the sim is the clock
                    continue
                if ahead < -0.5:  # cannot keep up: do not try to catch up in a burst
                    self._wall0 = now - (w.time_s - self._sim0) / speed
            await asyncio.sleep(0)

    def _h(self, frame: str = "") -> Header:
        return Header(stamp_s=self.world.time_s, frame=frame)

    def _publish_due(self) -> None:
        """Publish what is due; a sensor nobody subscribes to is neither computed nor sent
        (Zenoh matching status), except the clock, which everyone's time follows."""
        w, e = self.world, self.every
        t = w.time_s
        if e["clock"].due(t):
            self.pub_clock.put(Clock(sim_time_s=t, real_time_factor=self.rtf, camera_frames_skipped=self.frames_skipped))
        if e["odom"].due(t) and self.pub_odom.matching:
            o = w.odom()
            self.pub_odom.put(Odometry(header=self._h("odom"), pose=Pose2D(x_m=o.x_m, y_m=o.y_m, theta_rad=o.theta_rad),
                                       linear_mps=o.v_mps, angular_radps=o.w_radps))
        if e["joints"].due(t):
            self._publish_joints()
        if e["wrench"].due(t):
            if self.pub_fingers.matching:
                f = w.finger_wrenches()
                self.pub_fingers.put(FingerWrenches(header=self._h(), left=_wrench(f[0]), right=_wrench(f[1])))
            if self.pub_plate.matching:
                self.pub_plate.put(ForcePlateWrench(header=self._h("forceplate"), wrench=_wrench(w.forceplate_wrench())))
            if self.pub_ir.matching:
                self.pub_ir.put(PalmIR(header=self._h(), blocked=w.palm_ir()))
        if e["laser"].due(t) and self.pub_laser.matching:
            line = w.laser_line()
            self.pub_laser.put(LaserScan(
                header=Header(stamp_s=line.stamp_s, frame="laser"), angle_min_rad=line.angle_min_rad,
                angle_increment_rad=line.angle_increment_rad, range_min_m=w.rd.laser.range_min_m, range_max_m=w.rd.laser.range_max_m,
                ranges_m=line.ranges_m, intensities=line.intensities, tilt_rad=line.tilt_rad,
                carriage_height_m=line.carriage_height_m, scan_time_s=1.0 / w.rd.laser.line_rate_hz))
        if e["camera"].due(t):
            wanted = [name for name, pub in self.pub_cams.items() if pub.matching]
            due = [name for name in wanted if name not in self._cams_rendering]
            busy = [name for name in wanted if name in self._cams_rendering]
            if busy and self.config.camera_lockstep:
                self._cams_waiting = busy  # rendered at this step once their last frame is back (_run)
            else:
                self.frames_skipped += len(busy)
            if due:
                self._render_cameras(due)
        if e["truth"].due(t) and self.pub_truth.matching:
            self.pub_truth.put(self._truth())
        if e["estop"].due(t):
            self._publish_estop()

    def _publish_joints(self) -> None:
        w = self.world
        if self.pub_zen.matching:
            z = w.zenither_state()
            self.pub_zen.put(ZenitherState(header=self._h(), height_m=float(z.position[0]), velocity_mps=float(z.velocity[0]),
                                           target_m=float(z.target[0]), moving=bool(abs(z.velocity[0]) > 1e-3)))
        if self.pub_tilt.matching:
            ts = w.tilt_state()
            self.pub_tilt.put(TiltState(header=self._h(), angle_rad=float(ts.position[0]), velocity_radps=float(ts.velocity[0]),
                                        target_rad=float(ts.target[0]), moving=bool(abs(ts.velocity[0]) > 1e-3)))
        if self.pub_arm.matching:
            a = w.arm_state()
            self.pub_arm.put(ArmState(header=self._h(), positions_rad=a.position, velocities_radps=a.velocity,
                                      efforts_nm=np.zeros(5), target_rad=a.target,
                                      at_target=bool(np.max(np.abs(a.position - a.target)) < 0.01)))
        if self.pub_grip.matching:
            g = w.gripper_state()
            self.pub_grip.put(GripperState(header=self._h(), aperture_m=float(g["aperture_m"]), effort_n=float(g["effort_n"]),
                                           target_m=float(g["target_m"])))
        if self.pub_pt.matching:
            p = w.pantilt_state()
            self.pub_pt.put(PanTiltState(header=self._h(), pan_rad=float(p.position[0]), tilt_rad=float(p.position[1]),
                                         moving=bool(np.max(np.abs(p.velocity)) > 1e-3)))

    async def _lockstep_cameras(self) -> None:
        """``camera_lockstep``: the physics is at a frame time of cameras whose last frame is still
        rendering; wait for them (wall-bounded), then render this step for them, so every camera
        keeps its robot-time rate whatever the renders cost."""
        waiting, self._cams_waiting = self._cams_waiting, []
        deadline = time.monotonic() + self.config.camera_lockstep_wait_s
        while any(n in self._cams_rendering for n in waiting) and (left := deadline - time.monotonic()) > 0:
            self._frames_done.clear()
            try:
                await within(self._frames_done.wait(), left)
            except TimeoutError:
                break
        ready = [n for n in waiting if n not in self._cams_rendering and self.pub_cams[n].matching]
        self.frames_skipped += sum(1 for n in waiting if n in self._cams_rendering)
        if ready:
            self._render_cameras(ready)

    def _render_cameras(self, names: list[str]) -> None:
        """Copy this step's state for ``names`` and hand it to the render thread; the frames
        are encoded there and published from the loop when they are done."""
        state = self.world.render_state(names)
        self._cams_rendering.update(names)
        loop = asyncio.get_running_loop()
        fut = self.renders.submit(state, names, then=lambda frames: [self._image(f) for f in frames])

        def done(f) -> None:
            try:
                loop.call_soon_threadsafe(self._publish_frames, names, f)
            except RuntimeError:  # the loop has closed (shutting down)
                pass

        fut.add_done_callback(done)

    def _publish_frames(self, names: list[str], fut) -> None:
        self._cams_rendering.difference_update(names)
        self._frames_done.set()
        try:
            images = fut.result()
        except Exception as exc:
            if not self.renders.closing:  # a frame cut short by the stop is no error
                self.count_error("camera render", exc)
            return
        for img in images:
            self.pub_cams[img.camera].put(img)

    def _image(self, frame) -> Image:
        """A rendered frame as the wire message (in the render thread: encoding is its cost)."""
        h, wd = frame.rgb.shape[:2]
        enc = self.config.camera_encoding
        if enc == "rgb8":
            data = np.ascontiguousarray(frame.rgb).tobytes()
        else:
            ok, buf = cv2.imencode(".jpg" if enc == "jpeg" else ".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
            if not ok:
                raise RuntimeError(f"cannot encode {frame.name} as {enc}")
            data = buf.tobytes()
        return Image(header=Header(stamp_s=frame.stamp_s, frame=f"{frame.name}_optical"), camera=frame.name, width=wd, height=h,
                     encoding=enc, data=data, intrinsics=CameraIntrinsics(fx=frame.fx, fy=frame.fy, cx=frame.cx, cy=frame.cy),
                     T_camera_in_base=frame.T_camera_in_base)

    def _publish_estop(self) -> None:
        engaged = self.world.estopped
        self.pub_estop.put(EStopState(header=self._h(), engaged=engaged, reason=self.estop_reason if engaged else ""))

    def _truth(self) -> Truth:
        tr = self.world.truth()
        objs = []
        kinds = {o.name: o.kind for o in self.world.built.objects}
        for name, o in tr["objects"].items():
            objs.append(ObjectTruth(name=name, category=kinds.get(name, ""), pose=Pose3D(position_m=tuple(o["pos_m"]), quat_wxyz=tuple(o["quat_wxyz"]))))
        r = tr["robot"]
        return Truth(header=self._h("world"), scenario=self.world.scenario.name,
                     robot=Pose2D(x_m=r["x_m"], y_m=r["y_m"], theta_rad=r["yaw_rad"]), objects=objs,
                     gripper_contacts=[ContactTruth(**c) for c in tr["gripper_contacts"]],
                     laser_spot_world_m=None if tr["laser_spot_m"] is None else tuple(tr["laser_spot_m"]),
                     finger_pads_world_m=[tuple(p) for p in tr["finger_pads_m"]])

    async def teardown(self) -> None:
        try:
            self.world.set_base_cmd(0.0, 0.0)
            self._physics.cancel()  # no new frames; the render thread gets the CPU to finish its last
            await asyncio.gather(self._physics, return_exceptions=True)
            t0 = time.monotonic()
            await asyncio.to_thread(self.renders.close, 1.5)
            self.log.info("render thread %s in %.2f s", "still busy" if self.renders.alive else "stopped", time.monotonic() - t0)
            self.world.close()
        except Exception:
            pass


def _wrench(v: np.ndarray) -> Wrench:
    v = np.asarray(v, float)
    if not np.all(np.isfinite(v)):
        v = np.nan_to_num(v)
    return Wrench(force_n=tuple(v[:3]), torque_nm=tuple(v[3:6]))
