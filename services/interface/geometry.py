"""Camera geometry of the laser-pointer interface (002 sec 4.1, 4.2; 003 sec IV-A; 001 sec 4.1).

Pure numpy: pixels to rays in `base`, projection, pointing the pan/tilt stereo pair at a
point, triangulating a stereo pixel pair, the two-step approach rule for far clicks, click
validation and pixel clicks turned into 3D by the nearest range return along the pixel's ray.

Conventions (stated once, used everywhere here):

- Frames: `base` is on the floor midway between the drive wheels, x forward, y left, z up.
- Camera frames are OpenCV's pinhole frame: x right, y down, z forward (along the optical
  axis). A camera pose is a 4x4 homogeneous transform *camera-in-base* `T_base_cam`, so that
  ``p_base = T_base_cam @ [p_cam, 1]``.
- Pixels: (u, v) = (column, row); (0, 0) is the *centre* of the top-left pixel (OpenCV), so
  the principal point of a symmetric W x H camera is ((W - 1) / 2, (H - 1) / 2).
- MuJoCo cameras look along their -z with y up (x right). `opencv_from_mujoco_camera`
  converts a MuJoCo camera pose to the OpenCV convention; `intrinsics_from_fovy` builds the
  pinhole of a MuJoCo camera from its vertical field of view.

Run ``python -m services.interface.geometry`` to print a worked example.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from services.interface.config import ApproachConfig, ClickConfig, StereoConfig

# MuJoCo camera axes (x right, y up, look -z) to OpenCV (x right, y down, look +z):
# flip y and z. R_base_cv = R_base_mj @ _MJ_TO_CV.
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (OpenCV convention, no distortion: the sim renders none)."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px],
                         [0.0, 0.0, 1.0]])

    @property
    def centre_px(self) -> tuple[float, float]:
        """The image centre (u, v), where a pointed camera puts its target."""
        return ((self.width_px - 1) / 2.0, (self.height_px - 1) / 2.0)


def intrinsics_from_fovy(width_px: int, height_px: int, fovy_deg: float) -> CameraIntrinsics:
    """Pinhole of a MuJoCo camera: square pixels, vertical FoV `fovy_deg`, centred principal point.

    002 sec 2 gives the stereo cameras a 52 deg diagonal FoV (sec 4.1: 40 deg x 30 deg lenses).
    """
    if not (0.0 < fovy_deg < 180.0):
        raise ValueError(f"fovy_deg must be in (0, 180), got {fovy_deg}")
    f = 0.5 * height_px / np.tan(np.deg2rad(fovy_deg) / 2.0)
    return CameraIntrinsics(f, f, (width_px - 1) / 2.0, (height_px - 1) / 2.0, width_px, height_px)


def pose_matrix(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """4x4 transform from a position (3,) and a rotation matrix (3x3 or MuJoCo's flat 9)."""
    t = np.eye(4)
    t[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    t[:3, 3] = np.asarray(position, dtype=np.float64).reshape(3)
    return t


def opencv_from_mujoco_camera(t_base_mjcam: np.ndarray) -> np.ndarray:
    """Camera-in-base pose of a MuJoCo camera (looks -z, y up) in the OpenCV convention.

    Feed it e.g. ``inv(T_world_base) @ pose_matrix(data.cam_xpos[i], data.cam_xmat[i])``.
    """
    t = np.array(t_base_mjcam, dtype=np.float64, copy=True)
    t[:3, :3] = t[:3, :3] @ _MJ_TO_CV
    return t


def mujoco_from_opencv_camera(t_base_cvcam: np.ndarray) -> np.ndarray:
    """The inverse of `opencv_from_mujoco_camera`: an OpenCV-convention pose as MuJoCo's."""
    return opencv_from_mujoco_camera(t_base_cvcam)  # the axis flip is its own inverse


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pixel_rays(uv_px: np.ndarray, k: CameraIntrinsics,
               t_base_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays in base through pixels: (origin_base (3,), unit directions_base (N, 3)).

    `uv_px` is (2,) or (N, 2). A single pixel gives directions of shape (1, 3).
    """
    uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
    d_cam = np.stack([(uv[:, 0] - k.cx_px) / k.fx_px, (uv[:, 1] - k.cy_px) / k.fy_px,
                      np.ones(len(uv))], axis=1)
    d_base = d_cam @ np.asarray(t_base_cam)[:3, :3].T
    d_base /= np.linalg.norm(d_base, axis=1, keepdims=True)
    return np.asarray(t_base_cam, dtype=np.float64)[:3, 3].copy(), d_base


def project_points(points_base: np.ndarray, k: CameraIntrinsics,
                   t_base_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project base points into a camera: (uv_px (N, 2), depth_m (N,) along the optical axis).

    Points behind the camera (depth <= 0) get NaN pixels.
    """
    p = np.atleast_2d(np.asarray(points_base, dtype=np.float64))
    t_cam_base = np.linalg.inv(t_base_cam)
    p_cam = p @ t_cam_base[:3, :3].T + t_cam_base[:3, 3]
    z = p_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k.fx_px * p_cam[:, 0] / z + k.cx_px, k.fy_px * p_cam[:, 1] / z + k.cy_px],
                      axis=1)
    uv[z <= 0.0] = np.nan
    return uv, z


# --------------------------------------------------------------------------------------------
# Triangulation (002 sec 4.1 step 3)


@dataclass(frozen=True)
class Triangulation:
    """A triangulated point and how much to trust it.

    `uncertainty_m` combines the gap between the two rays (a mismatch or calibration error
    shows there) and the depth error expected from the pixel noise, which grows with the square
    of the depth: sigma_z = z^2 sqrt(2) sigma_px / (f b). That growth is why the papers ask for a
    second click from about 1 m (002 sec 4.2, 003 sec IV-A).
    """

    point_base: np.ndarray
    uncertainty_m: float
    ray_gap_m: float
    depth_m: float
    baseline_m: float
    reprojection_px: float  # the larger of the two images' pixel residuals


def closest_points_between_rays(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray,
                                d2: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    """Midpoint of the common perpendicular of two rays: (midpoint, gap_m, s1_m, s2_m).

    s1, s2 are the distances along the unit directions d1, d2 of the closest points. Nearly
    parallel rays give s1 = s2 = inf and a NaN midpoint.
    """
    d1 = d1 / np.linalg.norm(d1)
    d2 = d2 / np.linalg.norm(d2)
    w0 = o1 - o2
    b = float(d1 @ d2)
    d, e = float(d1 @ w0), float(d2 @ w0)
    denom = 1.0 - b * b
    if denom < 1e-12:
        return np.full(3, np.nan), float("inf"), float("inf"), float("inf")
    s1 = (b * e - d) / denom
    s2 = (e - b * d) / denom
    p1, p2 = o1 + s1 * d1, o2 + s2 * d2
    return 0.5 * (p1 + p2), float(np.linalg.norm(p1 - p2)), float(s1), float(s2)


def triangulate_pixels(uv_left_px: np.ndarray, uv_right_px: np.ndarray,
                       k_left: CameraIntrinsics, t_base_left: np.ndarray,
                       k_right: CameraIntrinsics, t_base_right: np.ndarray,
                       cfg: StereoConfig = StereoConfig()) -> Triangulation | None:
    """Triangulate one left/right pixel pair into base by the midpoint method (002 sec 4.1).

    Returns None when the rays do not meet in front of both cameras within the configured
    depth range, pass further apart than `max_ray_gap_m`, or the midpoint reprojects more than
    `max_reprojection_px` from either pixel (not the same point: near the cameras two
    mismatched rays can pass close to each other, but not reproject well).
    """
    o1, d1 = pixel_rays(uv_left_px, k_left, t_base_left)
    o2, d2 = pixel_rays(uv_right_px, k_right, t_base_right)
    mid, gap, s1, s2 = closest_points_between_rays(o1, d1[0], o2, d2[0])
    if not np.isfinite(gap) or s1 <= 0.0 or s2 <= 0.0:
        return None
    if gap > cfg.max_ray_gap_m:
        return None
    depth = float((mid - o1) @ (np.asarray(t_base_left)[:3, 2]))  # along the left optical axis
    if not (cfg.min_depth_m <= depth <= cfg.max_depth_m):
        return None
    reproj = 0.0
    for uv, k, t in ((uv_left_px, k_left, t_base_left), (uv_right_px, k_right, t_base_right)):
        uv_hat, _ = project_points(mid, k, t)
        reproj = max(reproj, float(np.linalg.norm(uv_hat[0] - np.asarray(uv, dtype=np.float64))))
    if not reproj <= cfg.max_reprojection_px:
        return None
    baseline_vec = o2 - o1
    # only the baseline component across the viewing direction gives disparity
    b_perp = float(np.linalg.norm(baseline_vec - (baseline_vec @ d1[0]) * d1[0]))
    f = 0.5 * (k_left.fx_px + k_right.fx_px)
    # the disparity is the difference of two noisy pixel positions: sqrt(2) sigma_px
    sigma_depth = depth * depth * np.sqrt(2.0) * cfg.pixel_sigma_px / (f * max(b_perp, 1e-9))
    return Triangulation(mid, float(np.hypot(gap, sigma_depth)), gap, depth, b_perp, reproj)


# --------------------------------------------------------------------------------------------
# Pointing the pan/tilt stereo pair (002 sec 4.1 step 2)


@dataclass(frozen=True)
class PanTiltHead:
    """A reference pan/tilt head: pan about base z, then tilt about the panned y axis.

    This is the kinematic shape of EL-E's head (002 Fig. 2: a 2-DoF pan/tilt unit carrying the
    stereo rig above the omni camera). Positive tilt looks *down* (right-hand rotation about
    y-left). The cameras look along the tilted x axis, left camera at +baseline/2 along the
    tilted y axis. The robot description (`services/common/robot.py`) is the authority for the
    numbers; any camera-in-base function of (pan, tilt) can be handed to `aim_pan_tilt`.
    """

    pan_origin_base: tuple[float, float, float] = (0.0, 0.0, 1.6)
    tilt_offset_pan: tuple[float, float, float] = (0.0, 0.0, 0.05)
    camera_offset_tilt: tuple[float, float, float] = (0.03, 0.0, 0.04)
    baseline_m: float = 0.09
    pan_limits_rad: tuple[float, float] = (-np.pi, np.pi)
    tilt_limits_rad: tuple[float, float] = (-np.pi / 3, np.pi / 2)

    def _camera_in_base(self, pan_rad: float, tilt_rad: float, y_offset_m: float) -> np.ndarray:
        # OpenCV camera axes expressed in the tilt frame: x_cv = -y, y_cv = -z, z_cv = +x
        r_tilt_cv = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        r_base_tilt = rot_z(pan_rad) @ rot_y(tilt_rad)
        p_pan = np.asarray(self.tilt_offset_pan)
        cam_tilt = np.asarray(self.camera_offset_tilt) + np.array([0.0, y_offset_m, 0.0])
        pos = np.asarray(self.pan_origin_base) + rot_z(pan_rad) @ p_pan + r_base_tilt @ cam_tilt
        return pose_matrix(pos, r_base_tilt @ r_tilt_cv)

    def centre_in_base(self, pan_rad: float, tilt_rad: float) -> np.ndarray:
        """Pose of the midpoint between the two cameras, looking where both look."""
        return self._camera_in_base(pan_rad, tilt_rad, 0.0)

    def left_in_base(self, pan_rad: float, tilt_rad: float) -> np.ndarray:
        return self._camera_in_base(pan_rad, tilt_rad, +0.5 * self.baseline_m)

    def right_in_base(self, pan_rad: float, tilt_rad: float) -> np.ndarray:
        return self._camera_in_base(pan_rad, tilt_rad, -0.5 * self.baseline_m)

    def pair_in_base(self, pan_rad: float, tilt_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) camera-in-base poses."""
        return self.left_in_base(pan_rad, tilt_rad), self.right_in_base(pan_rad, tilt_rad)


def pair_centre(camera_pair_in_base: Callable[[float, float], tuple[np.ndarray, np.ndarray]]
                ) -> Callable[[float, float], np.ndarray]:
    """Adapt a (left, right) pose function to the pose of the pair's midpoint.

    For `RobotDescription.stereo_in_base`: ``aim_pan_tilt(p, pair_centre(robot.stereo_in_base))``
    centres p between the two images. The cameras of a pair are parallel, so the midpoint takes
    the left camera's orientation.
    """
    def centre(pan_rad: float, tilt_rad: float) -> np.ndarray:
        t_l, t_r = camera_pair_in_base(pan_rad, tilt_rad)
        t = np.array(t_l, dtype=np.float64, copy=True)
        t[:3, 3] = 0.5 * (np.asarray(t_l)[:3, 3] + np.asarray(t_r)[:3, 3])
        return t
    return centre


@dataclass(frozen=True)
class PanTiltSolution:
    pan_rad: float
    tilt_rad: float
    residual_rad: float  # angle between the optical axis and the target at the solution
    converged: bool      # False: iteration cap hit, or the target is outside the joint limits


def _angular_residual(target_base: np.ndarray, t_base_cam: np.ndarray) -> np.ndarray:
    p = np.linalg.inv(t_base_cam)
    q = p[:3, :3] @ target_base + p[:3, 3]
    return np.array([np.arctan2(q[0], q[2]), np.arctan2(q[1], q[2])])


def _axis_angle(target_base: np.ndarray, t_base_cam: np.ndarray) -> float:
    """Angle (rad) between the camera's optical axis and the direction to the target."""
    v = target_base - t_base_cam[:3, 3]
    c = v @ t_base_cam[:3, 2] / max(float(np.linalg.norm(v)), 1e-12)
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def aim_pan_tilt(target_base: np.ndarray,
                 camera_in_base: Callable[[float, float], np.ndarray],
                 cfg: StereoConfig = StereoConfig(),
                 pan_limits_rad: tuple[float, float] = (-np.pi, np.pi),
                 tilt_limits_rad: tuple[float, float] = (-np.pi / 2, np.pi / 2),
                 grid_steps: int = 13) -> PanTiltSolution:
    """Pan/tilt angles that put `target_base` on the optical axis of `camera_in_base(pan, tilt)`.

    A coarse grid over the joint ranges gives the start (so targets beside or behind the head
    are handled), then Gauss-Newton on the target's angular offset from the optical axis with
    a finite-difference Jacobian, clipped to the joint limits. It works for any head (cameras
    offset from the axes, any sign convention) as long as `camera_in_base` returns the
    OpenCV-convention pose. Pass the midpoint of the pair to centre the target between the
    two images. `converged` is False when the target cannot be centred within the limits.
    """
    target = np.asarray(target_base, dtype=np.float64).reshape(3)
    lo = np.array([pan_limits_rad[0], tilt_limits_rad[0]])
    hi = np.array([pan_limits_rad[1], tilt_limits_rad[1]])
    grid = [np.array([a, b]) for a in np.linspace(lo[0], hi[0], grid_steps)
            for b in np.linspace(lo[1], hi[1], max(3, grid_steps // 2))]
    x = min(grid, key=lambda g: _axis_angle(target, camera_in_base(*g)))
    eps = 1e-6
    for _ in range(cfg.aim_max_iterations):
        r = _angular_residual(target, camera_in_base(*x))
        if np.linalg.norm(r) < cfg.aim_tolerance_rad:
            break
        jac = np.empty((2, 2))
        for j in range(2):
            dx = np.zeros(2)
            dx[j] = eps
            jac[:, j] = (_angular_residual(target, camera_in_base(*(x + dx))) - r) / eps
        step = -np.linalg.lstsq(jac, r, rcond=None)[0]
        step = np.clip(step, -0.25 * np.pi, 0.25 * np.pi)
        x_new = np.clip(x + step, lo, hi)
        if np.allclose(x_new, x, atol=1e-12):
            break  # pinned at a limit
        x = x_new
    angle = _axis_angle(target, camera_in_base(*x))
    converged = bool(angle < 10 * cfg.aim_tolerance_rad)
    return PanTiltSolution(float(x[0]), float(x[1]), angle, converged)


def ray_aim_point(origin_base: np.ndarray, direction_base: np.ndarray,
                  cfg: StereoConfig = StereoConfig(), floor_z_m: float = 0.0) -> np.ndarray:
    """A point to aim the stereo pair at, given only the omni camera's ray to the spot.

    The omni camera gives a direction, not a depth. Where the ray meets the floor (within
    `aim_max_range_m`) that is the farthest the spot can be, and a spot on a table or an object
    lies on the same ray a little nearer; otherwise `aim_default_range_m` along the ray. The
    stereo pair's 40 x 30 deg field of view absorbs the parallax of the wrong depth.
    """
    o = np.asarray(origin_base, dtype=np.float64).reshape(3)
    d = np.asarray(direction_base, dtype=np.float64).reshape(3)
    d = d / np.linalg.norm(d)
    s = cfg.aim_default_range_m
    if d[2] < -1e-6:
        s_floor = (floor_z_m - o[2]) / d[2]
        if 0.0 < s_floor:
            s = min(s_floor, cfg.aim_max_range_m)
    return o + s * d


# --------------------------------------------------------------------------------------------
# The two-step approach for far points (002 sec 4.2, 4.5; 003 sec IV-A)


@dataclass(frozen=True)
class ApproachDecision:
    """What to do with a click: use it, or drive closer and ask for a second click.

    `goal_xy_base` / `goal_heading_rad`: where to stop, `second_click_distance_m` short of the
    point on the straight line to it, facing it (None when no drive is needed).
    """

    second_click_needed: bool
    distance_m: float
    goal_xy_base: tuple[float, float] | None
    goal_heading_rad: float | None
    reason: str


def approach_decision(point_base: np.ndarray,
                      cfg: ApproachConfig = ApproachConfig()) -> ApproachDecision:
    """002 sec 4.2: drive toward p_l until within 1.0 m, then the user clicks a second time.

    Distance is horizontal from the base origin (the drive is planar). Stereo error grows with
    the square of the distance, so only near clicks are trusted for behaviour decisions
    (002 sec 4.2 last paragraph).
    """
    p = np.asarray(point_base, dtype=np.float64).reshape(3)
    dist = float(np.hypot(p[0], p[1]))
    if dist <= cfg.second_click_distance_m:
        return ApproachDecision(False, dist, None, None,
                                f"click {dist:.2f} m away is within "
                                f"{cfg.second_click_distance_m:.2f} m: use it")
    heading = float(np.arctan2(p[1], p[0]))
    travel = dist - cfg.second_click_distance_m
    goal = (travel * np.cos(heading), travel * np.sin(heading))
    return ApproachDecision(True, dist, (float(goal[0]), float(goal[1])), heading,
                            f"click {dist:.2f} m away is beyond "
                            f"{cfg.second_click_distance_m:.2f} m: drive {travel:.2f} m closer "
                            f"and ask for a second click")


# --------------------------------------------------------------------------------------------
# Click validation and pixel clicks (issue 5 part 2; DESIGN sec 7; 001 sec 4.1 touch screen)


def validate_click(point: object, frame: str, cfg: ClickConfig = ClickConfig(),
                   points_base: np.ndarray | None = None,
                   sensor_origin_base: np.ndarray | None = None) -> str | None:
    """None if the click is usable, else a reason a user can read.

    Checks, in order: a known frame; three finite numbers; not on the robot; within
    `max_range_m`; height within [min_height_m, max_height_m]; and, when a point cloud and the
    sensor origin are given, not behind a surface (a range return on the line of sight from
    the sensor that is `occlusion_margin_m` nearer than the click).
    """
    if frame not in cfg.known_frames:
        return f"unknown frame {frame!r}; use one of {list(cfg.known_frames)}"
    try:
        p = np.asarray(point, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return f"click is not three numbers: {point!r}"
    if p.shape != (3,):
        return f"click must have 3 coordinates (x, y, z), got {p.size}"
    if not np.all(np.isfinite(p)):
        return f"click has non-finite coordinates {p.tolist()}"
    dist = float(np.hypot(p[0], p[1]))
    if dist < cfg.min_range_m:
        return f"click {dist:.2f} m from the base centre is on the robot itself"
    if dist > cfg.max_range_m:
        return f"click {dist:.2f} m away is beyond the {cfg.max_range_m:.1f} m range"
    if not (cfg.min_height_m <= p[2] <= cfg.max_height_m):
        return (f"click height {p[2]:.2f} m is outside [{cfg.min_height_m:.2f}, "
                f"{cfg.max_height_m:.2f}] m")
    if points_base is not None and sensor_origin_base is not None:
        blocker = occluding_point(p, np.asarray(sensor_origin_base, dtype=np.float64),
                                  np.asarray(points_base, dtype=np.float64), cfg)
        if blocker is not None:
            return (f"click is behind a surface: a range return at "
                    f"{np.round(blocker, 2).tolist()} m lies on the line of sight")
    return None


def occluding_point(point_base: np.ndarray, origin_base: np.ndarray, points_base: np.ndarray,
                    cfg: ClickConfig = ClickConfig()) -> np.ndarray | None:
    """The nearest range return that hides `point_base` from `origin_base`, or None."""
    v = point_base - origin_base
    dist = float(np.linalg.norm(v))
    if dist < 1e-9 or len(points_base) == 0:
        return None
    hit = nearest_return_along_ray(origin_base, v / dist, points_base, cfg.pixel_cone_rad)
    if hit is None or hit[1] >= dist - cfg.occlusion_margin_m:
        return None
    return hit[0]


def nearest_return_along_ray(origin_base: np.ndarray, direction_base: np.ndarray,
                             points_base: np.ndarray,
                             cone_rad: float) -> tuple[np.ndarray, float, int] | None:
    """Nearest point within a cone of half-angle `cone_rad` around a ray.

    Returns (point_base, range_m along the ray origin, number of points in the cone) or None.
    The nearest, not the closest-to-axis, because the first surface a ray meets is the one
    seen through that pixel; the cone tolerates the scan's sparsity.
    """
    pts = np.atleast_2d(np.asarray(points_base, dtype=np.float64))
    if pts.size == 0:
        return None
    d = np.asarray(direction_base, dtype=np.float64).reshape(3)
    d = d / np.linalg.norm(d)
    rel = pts - np.asarray(origin_base, dtype=np.float64).reshape(3)
    rng = np.linalg.norm(rel, axis=1)
    ok = np.isfinite(rng) & (rng > 1e-6)
    cos_angle = np.full(len(pts), -1.0)
    cos_angle[ok] = (rel[ok] @ d) / rng[ok]
    inside = ok & (cos_angle >= np.cos(cone_rad))
    if not np.any(inside):
        return None
    idx = np.flatnonzero(inside)
    best = idx[np.argmin(rng[idx])]
    return pts[best].copy(), float(rng[best]), int(len(idx))


@dataclass(frozen=True)
class PixelHit:
    """The 3D point a pixel click designates."""

    point_base: np.ndarray
    range_m: float
    candidates: int


def pixel_click_to_point(u_px: float, v_px: float, k: CameraIntrinsics, t_base_cam: np.ndarray,
                         points_base: np.ndarray,
                         cfg: ClickConfig = ClickConfig()) -> PixelHit | None:
    """A touch-screen click on a camera pixel to 3D: the nearest range return along its ray.

    The touch-screen interface of the earlier EL-E work (001 sec 4.1, Choi et al 2008).
    Returns None when the pixel is outside the image or no range return lies in the cone.
    """
    if not (np.isfinite(u_px) and np.isfinite(v_px)):
        return None
    if not (-0.5 <= u_px <= k.width_px - 0.5 and -0.5 <= v_px <= k.height_px - 0.5):
        return None
    o, d = pixel_rays(np.array([u_px, v_px]), k, t_base_cam)
    if cfg.pixel_method == "plane":
        return surface_hit_along_ray(o, d[0], points_base, cfg.pixel_cone_rad, cfg.pixel_depth_window_m)
    hit = nearest_return_along_ray(o, d[0], points_base, cfg.pixel_cone_rad)
    if hit is None:
        return None
    return PixelHit(hit[0], hit[1], hit[2])


def surface_hit_along_ray(origin_base: np.ndarray, direction_base: np.ndarray, points_base: np.ndarray,
                          cone_rad: float, depth_window_m: float) -> PixelHit | None:
    """Where a ray meets the first surface of a scan: the plane through the nearest returns.

    The paper's rule is the nearest range return along the ray (`nearest_return_along_ray`,
    ``pixel_method = "nearest"``). At grazing incidence a scan's rows lie far apart on the
    surface, so the cone holds few returns and the nearest sits at the near end of the cone's
    footprint (measured: 12 cm short on a table top 1.7 m away). Here the returns in the cone
    within ``depth_window_m`` of the nearest one (the first surface, not the floor behind it)
    get a least-squares plane, and the ray is intersected with it; with fewer than 3 returns,
    or a plane the ray runs along, the nearest return is used.
    """
    pts = np.atleast_2d(np.asarray(points_base, dtype=np.float64))
    nearest = nearest_return_along_ray(origin_base, direction_base, pts, cone_rad)
    if nearest is None:
        return None
    o = np.asarray(origin_base, dtype=np.float64).reshape(3)
    d = np.asarray(direction_base, dtype=np.float64).reshape(3)
    d = d / np.linalg.norm(d)
    rel = pts - o
    rng = np.linalg.norm(rel, axis=1)
    ok = np.isfinite(rng) & (rng > 1e-6)
    cos_angle = np.full(len(pts), -1.0)
    cos_angle[ok] = (rel[ok] @ d) / rng[ok]
    first = ok & (cos_angle >= np.cos(cone_rad)) & (rng <= nearest[1] + depth_window_m)
    cand = pts[first]
    if len(cand) >= 3:
        centre = cand.mean(axis=0)
        _, sv, vt = np.linalg.svd(cand - centre, full_matrices=False)
        normal = vt[-1]
        denom = float(normal @ d)
        if sv[1] > 1e-6 and abs(denom) > 0.1:  # a 2D spread, and the ray not along the plane
            t = float(normal @ (centre - o)) / denom
            if nearest[1] - depth_window_m <= t <= nearest[1] + 2 * depth_window_m:
                return PixelHit(o + t * d, t, int(len(cand)))
    return PixelHit(nearest[0], nearest[1], nearest[2])


if __name__ == "__main__":
    head = PanTiltHead()
    k = intrinsics_from_fovy(640, 480, 30.0)
    target = np.array([2.0, 0.5, 0.0])
    sol = aim_pan_tilt(target, head.centre_in_base)
    print(f"aim at {target} m: pan {np.rad2deg(sol.pan_rad):.2f} deg, "
          f"tilt {np.rad2deg(sol.tilt_rad):.2f} deg, residual {sol.residual_rad:.2e} rad")
    tl, tr = head.left_in_base(sol.pan_rad, sol.tilt_rad), head.right_in_base(sol.pan_rad,
                                                                              sol.tilt_rad)
    uvl, _ = project_points(target, k, tl)
    uvr, _ = project_points(target, k, tr)
    tri = triangulate_pixels(uvl[0], uvr[0], k, tl, k, tr)
    print(f"left {uvl[0]}, right {uvr[0]} -> {tri}")
    print(approach_decision(target))
