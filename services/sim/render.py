"""Camera renders off the physics loop: a thread of its own, with its own GL contexts (issue 14 item 5).

The physics loop used to render every camera frame and snapshot itself, so each render (and the
first renderer of each image size, seconds on a loaded machine) stopped the physics for its
length: 10 ``sim/snapshot`` queries froze the clock 1.6-3.4 s, and four streaming cameras held
the sim to a quarter of real time (``elle bench sim --render-only``).

Now the physics loop only copies the state a frame needs at the physics step it is due
(`SimWorld.render_state`: joint positions, mocap poses, the time and the poses the images carry)
and hands it to `RenderThread`, which poses its own ``MjData`` from that copy and renders with
its own `CameraRig`. MuJoCo's rule for threads: a GL context is current in one thread at a time
and ``mujoco.Renderer`` makes its own current before each render, so every renderer is created,
used and closed in this one thread; the model is shared read-only (``mjv_updateScene`` reads it,
``mj_step`` does not write it), and the bindings release the GIL inside MuJoCo's C calls, so the
physics steps while a frame renders. A frame shows the world at the step its state was copied,
stamped with that step's time, however late it is rendered.

    renders = RenderThread(robot_description, camera_config)
    frames = await asyncio.wrap_future(renders.submit(world.render_state(["omni"]), ["omni"]))
"""

from __future__ import annotations

import concurrent.futures
import logging
import os
import queue
import threading
from dataclasses import dataclass, field
from typing import Any, Callable

import mujoco
import numpy as np

from services.common.robot import RobotDescription
from services.sim.cameras import CameraConfig, CameraFrame, CameraRig

log = logging.getLogger("elle.sim.render")

RENDER_NICE = 10
"""How much nicer than the physics thread the render thread runs (Linux: per thread)."""


@dataclass
class RenderState:
    """What a render needs from one physics step, copied on the physics thread."""

    model: mujoco.MjModel
    seed: int                                  # the scenario's (the pixel-noise stream)
    time_s: float
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    poses: dict[str, np.ndarray] = field(default_factory=dict)   # camera -> T_camera_in_base it carries


class RenderThread:
    """One thread renders every camera frame; jobs run in the order submitted."""

    def __init__(self, robot: RobotDescription, cfg: CameraConfig = CameraConfig(), *, name: str = "sim-render"):
        self.rd, self.cfg = robot, cfg
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._rig: CameraRig | None = None
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self.rendered = 0
        self._closing = False
        self._tid: int | None = None
        self._thread = threading.Thread(target=self._main, name=name, daemon=True)
        self._thread.start()

    def submit(self, state: RenderState, cameras: list[str] | tuple[str, ...], *, noise: bool = True,
               then: Callable[[list[CameraFrame]], Any] | None = None) -> concurrent.futures.Future:
        """Render ``cameras`` from ``state`` in the render thread; the future's result is the
        frames, or ``then(frames)`` (run in the render thread too: encoding, say)."""
        fut: concurrent.futures.Future = concurrent.futures.Future()
        if not self._thread.is_alive():
            fut.set_exception(RuntimeError("the render thread has stopped"))
            return fut
        self._jobs.put((fut, state, tuple(cameras), noise, then))
        return fut

    def prepare(self, model: mujoco.MjModel, seed: int) -> concurrent.futures.Future:
        """Create the renderers of every camera size for ``model`` now rather than at each
        size's first frame (a GL context and an ``MjrContext`` each, ~0.3 s apiece). MuJoCo holds
        the GIL for most of that (~0.23 s idle, more under load), which stalls the physics thread
        too: the sim service calls this before its physics starts and at a reset when its config
        says ``renderers_at_start``; otherwise each size's renderer is made at its first frame."""
        fut: concurrent.futures.Future = concurrent.futures.Future()
        if not self._thread.is_alive():
            fut.set_exception(RuntimeError("the render thread has stopped"))
            return fut
        self._jobs.put((fut, model, seed))
        return fut

    @property
    def closing(self) -> bool:
        return self._closing

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop: the jobs not yet rendered are cancelled (a job being rendered stops after its
        current camera), the GL contexts freed in their thread."""
        self._closing = True
        if self._thread.is_alive():
            self._jobs.put(None)
            if self._tid is not None:  # finish at the process's priority, not below it
                try:
                    os.setpriority(os.PRIO_PROCESS, self._tid, os.getpriority(os.PRIO_PROCESS, 0))
                except OSError:  # raising a priority back may need privileges
                    pass
            self._thread.join(timeout_s)

    # -- the thread -------------------------------------------------------------------------------
    def _main(self) -> None:
        try:
            # below the physics thread in the CPU's eyes (Linux nice is per thread; the GL
            # driver's worker threads made from here inherit it): on a loaded machine the
            # physics keeps its pace and the frames come slower
            self._tid = threading.get_native_id()
            os.setpriority(os.PRIO_PROCESS, self._tid, min(19, os.getpriority(os.PRIO_PROCESS, 0) + RENDER_NICE))
        except (AttributeError, OSError) as exc:
            log.debug("render thread priority unchanged: %s", exc)
        try:
            while True:
                job = self._jobs.get()
                if job is None:
                    return
                fut = job[0]
                if self._closing:
                    fut.cancel()
                if not fut.set_running_or_notify_cancel():
                    continue
                try:
                    if len(job) == 3:  # prepare(model, seed)
                        self._use(job[1], job[2])
                        fut.set_result(self._rig.prepare())  # the rig's lazy renderers, made now
                        continue
                    _, state, cameras, noise, then = job
                    frames = self._render(state, cameras, noise)
                    fut.set_result(then(frames) if then is not None else frames)
                except BaseException as exc:  # handed to the caller, never kills the thread
                    fut.set_exception(exc)
        finally:
            self._close_rig()

    def _render(self, state: RenderState, cameras: tuple[str, ...], noise: bool) -> list[CameraFrame]:
        self._use(state.model, state.seed)
        m, d = self._model, self._data
        d.qpos[:] = state.qpos
        d.mocap_pos[:] = state.mocap_pos
        d.mocap_quat[:] = state.mocap_quat
        d.time = state.time_s
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        mujoco.mj_flex(m, d)  # a sheet's (the dollar bill's) vertices
        frames = []
        for name in cameras:
            if self._closing:
                raise RuntimeError("the render thread is stopping")
            frame = self._rig.render(d, name, noise)
            frame.T_camera_in_base = state.poses.get(name, frame.T_camera_in_base)
            frames.append(frame)
            self.rendered += 1
        return frames

    def _use(self, model: mujoco.MjModel, seed: int) -> None:
        if model is not self._model:  # a reset built a new world: new renderers for it
            self._close_rig()
            self._rig = CameraRig(model, self.rd, self.cfg, seed=seed)
            self._data = mujoco.MjData(model)
            self._model = model

    def _close_rig(self) -> None:
        if self._rig is not None:
            try:
                self._rig.close()
            except Exception as exc:  # a context that will not free must not stop the thread
                log.warning("could not close the renderers: %s", exc)
        self._rig = self._data = self._model = None
