"""Safety screen from the tilted-down laser (001 sec 4.6.2).

While EL-E drives, the carriage is at ~0.9 m and the laser looks down and ahead. Points more
than 2 cm above the floor are obstacles (table tops, people); points below the floor are a
drop-off (a descending stair); and if the floor itself appears to slope down away from the
robot, the robot is tilting backwards (e.g. over a thick cable). The pitch is the slope of the
least-squares plane z = a*x + b*y through the floor returns and the base origin (which stays on
the floor): a robot pitched nose-up by phi sees the floor ahead at z = -x tan(phi). From one
line, a drop-off under the whole line is indistinguishable from a tilt; both stop the robot.

    python -c "from services.perception.safety import safety_screen; import numpy as np; print(safety_screen(np.array([[1.0, 0.0, 0.0], [1.0, 0.1, 0.3]], dtype=np.float32)))"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.perception.config import SafetyConfig
from services.perception.surface import check_points


@dataclass(frozen=True)
class SafetyResult:
    """Stop conditions from one safety-screen line or scan (001 sec 4.6.2)."""

    obstacle: bool
    obstacle_index: np.ndarray  # int64[K], points > 2 cm above the floor (indices after self-filtering)
    closest_obstacle_m: float  # horizontal distance from the robot, inf if none
    drop_off: bool
    drop_off_index: np.ndarray  # int64[K], points below the floor
    tilt_back: bool
    pitch_back_rad: float  # estimated nose-up pitch from the floor's slope; 0 if unknown

    @property
    def stop(self) -> bool:
        return self.obstacle or self.drop_off or self.tilt_back


def _clustered(idx: np.ndarray, xy: np.ndarray, config: SafetyConfig) -> np.ndarray:
    """The points of `idx` lying in grid cells with at least min_points of them."""
    if len(idx) == 0:
        return idx
    cells = np.floor(xy[idx] / config.cell_m).astype(np.int64)
    _, inv, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    return idx[counts[inv.ravel()] >= config.min_points]


def safety_screen(points_base: np.ndarray, floor_z_m: float = 0.0, robot_xy: np.ndarray = (0.0, 0.0),
                  config: SafetyConfig = SafetyConfig(), laser_xyz_base: np.ndarray | None = None) -> SafetyResult:
    """Obstacles, drop-offs and tilting back from the tilted-down laser (001 sec 4.6.2).

    Returns within `self_radius_m` of the laser (`laser_xyz_base`: the carriage the laser
    hangs from) are the robot itself and are ignored. An obstacle or drop-off needs
    `min_points` returns in one `cell_m` grid cell, so single noisy returns do not stop the
    robot. The pitch is estimated too; a tilt-back stops it on its own.
    """
    pts = check_points(points_base).astype(np.float64)
    if laser_xyz_base is not None:
        own = np.linalg.norm(pts - np.asarray(laser_xyz_base, dtype=np.float64), axis=1) < config.self_radius_m
        pts = pts[~own]
    rel = pts[:, :2] - np.asarray(robot_xy, dtype=np.float64)
    horiz = np.hypot(rel[:, 0], rel[:, 1])
    near = horiz <= config.max_range_m
    h = pts[:, 2] - floor_z_m

    floor = near & (np.abs(h) <= config.floor_band_m) & (rel[:, 0] > 0.05)
    pitch, rms = 0.0, math.inf
    if floor.sum() >= max(config.min_points, 10):
        # The base origin stays on the floor, so the floor plane passes through it: z = a x + b y.
        # One tilted line lies at nearly constant x, and the plane through it and the origin
        # still gives the pitch. A drop-off under part of the line does not fit one plane.
        (a, b), *_ = np.linalg.lstsq(rel[floor], h[floor], rcond=None)
        pitch = float(-math.atan(a))
        rms = float(np.sqrt(np.mean((rel[floor] @ [a, b] - h[floor]) ** 2)))
    tilt_back = pitch > math.radians(config.tilt_back_threshold_deg) and rms < config.tilt_fit_rms_m

    obst = _clustered(np.nonzero(near & (h > config.obstacle_height_m))[0], rel, config)
    drop = _clustered(np.nonzero(near & (h < -config.drop_off_depth_m))[0], rel, config)
    obstacle = len(obst) > 0
    drop_off = len(drop) > 0
    closest = float(horiz[obst].min()) if obstacle else math.inf
    return SafetyResult(obstacle, obst, closest, drop_off, drop, tilt_back, pitch)
