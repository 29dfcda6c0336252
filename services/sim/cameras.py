"""Offscreen rendering of EL-E's cameras (omni, stereo pair, eye-in-hand) and a chase camera.

``mujoco.Renderer`` under ``MUJOCO_GL=egl`` (software on these machines, so shadows are off in
the model and frames are rendered only on demand: the service decides when someone subscribes).
Intrinsics follow from the vertical field of view of the pinhole model; poses are returned in
the OpenCV optical convention (x right, y down, z forward) in ``base``. Images get additive
Gaussian pixel noise (FireFly MV-like sensors, 002 sec 3).

    MUJOCO_GL=egl python -m services.sim.cameras     # renders each camera once and times it
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict

from services.common.robot import RobotDescription

_OMNI_VIEWS = ("omni", "omni_left", "omni_right")   # one catadioptric camera: one calibration

# MuJoCo camera frame (x right, y up, looking along -z) -> OpenCV optical frame.
_MJ_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


class CameraConfig(BaseModel):
    """Pixel noise and the calibration the images' poses carry (docs/architecture.md, Simulation conventions).

    Each image's ``T_camera_in_base`` is what the robot would compute, not MuJoCo's exact pose:
    the robot description's kinematics at the pan/tilt *encoder readings* (quantised,
    ``HeadSpec.pantilt_encoder_resolution_deg``), composed with a small extrinsic calibration
    error drawn once per scenario seed that no service knows. The hand camera keeps MuJoCo's pose.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")
    pixel_noise_sigma: float = 2.0     # grey levels, 1 sigma
    chase_width_px: int = 640
    chase_height_px: int = 480
    noise_bank: int = 3                # pre-drawn noise frames (drawing fresh noise costs ~15 ms a frame)
    # Multisample anti-aliasing of the offscreen renders per camera (MuJoCo's <quality offsamples>,
    # its default 4 for the others): a stand-in for a sensor's pixels integrating light over their
    # area, at the price of the render (software EGL on the 2-core machine, a 640 x 480 view: 99 ms
    # at 4 samples, 38 ms at 0). The omni views are rendered whenever the interface listens for the
    # laser (3 views at 10 Hz of robot time) and the camera lockstep makes the physics wait for
    # them: an idle stack ran at 0.55x real time at 4 samples, 0.92x at 0 (sim speed 2 asked). At
    # 0 only edge pixels change (0.3 % of the view) and `elle bench interface` (seed 1, 30 points)
    # detected 28/28 visible either way, error p50 9.8 / 10.2 mm, p90 15.3 / 16.0 mm, 0 false
    # clicks (2026-12-24): the omni views render without it; the stereo pair, the hand camera and
    # the chase view keep 4.
    msaa_samples: dict[str, int] = {"omni": 0, "omni_left": 0, "omni_right": 0}
    msaa_samples_default: int = 4
    pose_from_encoders: bool = True    # False: the exact MuJoCo pose (the sim before issue 9)
    extrinsic_error: bool = True
    # Calibration error of each camera's mount (head-to-camera / omni-to-base), per axis, 1 sigma.
    # No figure for EL-E's head is published; a checkerboard hand-eye calibration of a pan/tilt
    # camera typically leaves ~1-3 mrad and ~1-3 mm: 2 mrad / 2 mm taken (issue 9: "a few mrad").
    extrinsic_rot_sigma_rad: float = 0.002
    extrinsic_trans_sigma_m: float = 0.002
    # Left-right error of the stereo calibration on top (it sets the disparity, so depth): a
    # stereo calibration with ~0.2 px RMS reprojection error at f ~ 900 px (40 deg x 30 deg,
    # 640 x 480) is ~0.2 mrad.
    stereo_relative_rot_sigma_rad: float = 0.0002
    # The near clipping plane per camera (m). MuJoCo's <map znear> is a fraction of the model's
    # extent (0.01 x ~56 m in these scenes = 0.56 m), which clipped everything the wrist camera
    # looks at from 30 cm (002 sec 4.4.1) and hid the robot's own arm from the omni camera and
    # the stereo pair (a folded arm 0.3-0.6 m in front of them, where a real camera sees it): every
    # robot camera renders from 1 cm. A camera left out keeps the model's near plane (the chase
    # view; `{"hand": 0.01}` = the renders before 2026-12-22, the arm invisible to the head).
    near_clip_m: dict[str, float] = {n: 0.01 for n in ("hand", "omni", "omni_left", "omni_right", "stereo_left",
                                                        "stereo_right")}


@dataclass
class CameraFrame:
    rgb: np.ndarray                    # (H, W, 3) uint8
    fx: float
    fy: float
    cx: float
    cy: float
    T_camera_in_base: np.ndarray       # 4x4, OpenCV optical frame
    stamp_s: float
    name: str


def intrinsics(width_px: int, height_px: int, fovy_deg: float) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of MuJoCo's pinhole with square pixels; pixel centres at integers."""
    fy = (height_px / 2.0) / math.tan(math.radians(fovy_deg) / 2.0)
    return fy, fy, width_px / 2.0 - 0.5, height_px / 2.0 - 0.5


def small_rigid(rng: np.random.Generator, rot_sigma_rad: float, trans_sigma_m: float) -> np.ndarray:
    """4x4 rigid transform: rotation vector and translation drawn per axis with these sigmas."""
    w = rng.normal(0.0, rot_sigma_rad, 3)
    th = float(np.linalg.norm(w))
    k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    r = np.eye(3) if th < 1e-12 else np.eye(3) + math.sin(th) / th * k + (1.0 - math.cos(th)) / th ** 2 * (k @ k)
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = rng.normal(0.0, trans_sigma_m, 3)
    return t


def extrinsic_errors(cfg: CameraConfig, seed: int) -> dict[str, np.ndarray]:
    """Per-camera calibration error (pose reported = pose computed @ error), from the scenario seed.

    Its own generator (seeded from [seed, 9]) so switching it off leaves every other noise stream as it was.
    """
    names = ("omni", "stereo_left", "stereo_right", "hand", "chase")
    if not cfg.extrinsic_error:
        return {n: np.eye(4) for n in (*names, "omni_left", "omni_right")}
    rng = np.random.default_rng([int(seed), 9])
    omni = small_rigid(rng, cfg.extrinsic_rot_sigma_rad, cfg.extrinsic_trans_sigma_m)
    rig = small_rigid(rng, cfg.extrinsic_rot_sigma_rad, cfg.extrinsic_trans_sigma_m)
    out = {n: omni for n in _OMNI_VIEWS}
    out["stereo_left"] = rig @ small_rigid(rng, cfg.stereo_relative_rot_sigma_rad, 0.0)
    out["stereo_right"] = rig @ small_rigid(rng, cfg.stereo_relative_rot_sigma_rad, 0.0)
    out["hand"] = out["chase"] = np.eye(4)
    return out


class CameraRig:
    """Renders named cameras; one ``mujoco.Renderer`` per image size, created lazily."""

    def __init__(self, model: mujoco.MjModel, rd: RobotDescription, cfg: CameraConfig = CameraConfig(), seed: int = 0):
        self.m, self.cfg = model, cfg
        h = rd.head
        hc = rd.hand_camera.camera
        self.sizes = {
            "omni": (h.omni.width_px, h.omni.height_px),
            "omni_left": (h.omni.width_px, h.omni.height_px),
            "omni_right": (h.omni.width_px, h.omni.height_px),
            "stereo_left": (h.stereo.width_px, h.stereo.height_px),
            "stereo_right": (h.stereo.width_px, h.stereo.height_px),
            "hand": (hc.width_px, hc.height_px),
            "chase": (cfg.chase_width_px, cfg.chase_height_px),
        }
        self.rates_hz = {"omni": h.omni.rate_hz, "omni_left": h.omni.rate_hz, "omni_right": h.omni.rate_hz, "stereo_left": h.stereo.rate_hz, "stereo_right": h.stereo.rate_hz,
                         "hand": hc.rate_hz, "chase": 5.0}
        self._renderers: dict[tuple[int, int, int], mujoco.Renderer] = {}   # (width, height, samples)
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[:] = 0
        self._opt.geomgroup[:4] = 1          # groups 0-3 (docs/architecture.md)
        self._opt.sitegroup[:] = 0           # sites are bookkeeping, not things a camera sees
        self._rng = np.random.default_rng(seed)
        self._noise: dict[tuple[int, int], np.ndarray] = {}
        self._base_id = model.body("base").id

    @property
    def names(self) -> list[str]:
        return list(self.sizes)

    def prepare(self) -> int:
        """Make every camera's renderer now (one per image size and sample count); their number."""
        for name, (w, h) in self.sizes.items():
            self._renderer(w, h, self.samples(name))
        return len(self._renderers)

    def samples(self, name: str) -> int:
        """The camera's anti-aliasing samples (``CameraConfig.msaa_samples``)."""
        return int(self.cfg.msaa_samples.get(name, self.cfg.msaa_samples_default))

    def _renderer(self, w: int, h: int, n: int) -> mujoco.Renderer:
        r = self._renderers.get((w, h, n))
        if r is None:
            self.m.vis.quality.offsamples = n   # read when the renderer's context is made
            r = mujoco.Renderer(self.m, h, w)
            self._renderers[(w, h, n)] = r
        return r

    def _noise_frame(self, w: int, h: int) -> np.ndarray:
        bank = self._noise.get((w, h))
        if bank is None:
            bank = np.round(self._rng.normal(0.0, self.cfg.pixel_noise_sigma, (self.cfg.noise_bank, h, w, 3))).astype(np.int16)
            self._noise[(w, h)] = bank
        k = int(self._rng.integers(bank.shape[0]))
        dy, dx = int(self._rng.integers(h)), int(self._rng.integers(w))
        return np.roll(bank[k], (dy, dx), axis=(0, 1))

    def pose_in_base(self, data: mujoco.MjData, name: str) -> np.ndarray:
        cid = self.m.camera(name).id
        t_wc = np.eye(4)
        t_wc[:3, :3] = data.cam_xmat[cid].reshape(3, 3) @ _MJ_TO_OPTICAL
        t_wc[:3, 3] = data.cam_xpos[cid]
        t_wb = np.eye(4)
        t_wb[:3, :3] = data.xmat[self._base_id].reshape(3, 3)
        t_wb[:3, 3] = data.xpos[self._base_id]
        return np.linalg.inv(t_wb) @ t_wc

    def render(self, data: mujoco.MjData, name: str, noise: bool = True) -> CameraFrame:
        w, h = self.sizes[name]
        r = self._renderer(w, h, self.samples(name))
        near = self.cfg.near_clip_m.get(name)
        znear = float(self.m.vis.map.znear)
        if near is not None:
            self.m.vis.map.znear = near / max(float(self.m.stat.extent), 1e-9)
        try:
            r.update_scene(data, camera=name, scene_option=self._opt)
            rgb = r.render()
        finally:
            self.m.vis.map.znear = znear
        if noise and self.cfg.pixel_noise_sigma > 0:
            rgb = np.clip(rgb.astype(np.int16) + self._noise_frame(w, h), 0, 255).astype(np.uint8)
        fovy = float(self.m.cam_fovy[self.m.camera(name).id])
        fx, fy, cx, cy = intrinsics(w, h, fovy)
        return CameraFrame(rgb=rgb, fx=fx, fy=fy, cx=cx, cy=cy, T_camera_in_base=self.pose_in_base(data, name),
                           stamp_s=float(data.time), name=name)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


if __name__ == "__main__":
    import time

    from services.sim.world import SimWorld

    w = SimWorld("phone_on_table")
    for n in w.cameras.names:
        w.render(n)
        t = time.perf_counter()
        f = w.render(n)
        print(f"{n:13s} {f.rgb.shape} {1e3 * (time.perf_counter() - t):6.1f} ms  fx={f.fx:.1f}")
