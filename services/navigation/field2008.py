"""The 2008 robot's reactive drive (002 sec 4.2, 4.3.1), pure functions (no bus):

- `field_step`: one step of the potential-field controller: an attractive field toward the goal
  (the click, or in the second step the located object's centroid) whose influence stops at
  ``stop_m`` from the reference point, plus the repulsive field of the laser's obstacle point
  nearest the body (Khatib-style (1/rho - 1/rho_0) / rho^2 within ``repulse_range_m`` of the
  body's outline, 002's ref. [5] family); the resulting force is turned into a unicycle command (turn toward it, drive
  forward by how well the heading agrees, slow down near the stop).
- `edge_range_m`: how far the surface's edge is from the laser in a level line (docking, 002
  sec 4.3.1: "stopping when the surface is within ... 12 cm of the laser scanner"): the closest
  return inside the robot-wide corridor ahead.
- `edge_heading_rad`: the heading that faces the edge squarely (Fig. 7: "aligning itself with
  the edge"): the normal of the least-squares line through the h2* edge points.
- `dock_speed_mps`: the docking drive's forward speed from the edge's range.

    python -c "from services.navigation.field2008 import field_step; print(field_step((2.0, 0.5), [], 1.0))"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.navigation.config import Field2008Config


@dataclass(frozen=True)
class FieldCmd:
    """A command of the field controller; ``done`` once within ``stop_m`` of the goal."""

    linear_mps: float
    angular_radps: float
    done: bool
    phase: str
    distance_m: float  # from the reference point to the goal, less stop_m (what is left to go)
    force_xy: tuple[float, float] = (0.0, 0.0)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def body_distance(points_base_xy: np.ndarray, cfg: Field2008Config) -> np.ndarray:
    """Each point's distance from the robot's body seen from above: the rectangle from the
    base's back (``body_back_m``) to the carriage's front (``body_front_m``), ``body_half_width_m``
    to each side (0 inside)."""
    p = np.asarray(points_base_xy, dtype=float).reshape(-1, 2)
    dx = np.maximum.reduce([cfg.body_back_m - p[:, 0], np.zeros(len(p)), p[:, 0] - cfg.body_front_m])
    dy = np.maximum(np.abs(p[:, 1]) - cfg.body_half_width_m, 0.0)
    return np.hypot(dx, dy)


def repulsion(obstacles_base_xy: np.ndarray, cfg: Field2008Config) -> np.ndarray:
    """The repulsive force (base frame) of the obstacle point nearest the body: within
    ``repulse_range_m`` (rho_0) of the body it pushes away from the body's centre with
    k (1/rho - 1/rho_0) / rho^2, rho its distance from the body (clamped at ``min_rho_m``). The
    nearest point only, so a dense and a sparse return of the same thing push alike."""
    p = np.asarray(obstacles_base_xy, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p):
        return np.zeros(2)
    rho_all = body_distance(p, cfg)
    i = int(np.argmin(rho_all))
    rho = max(float(rho_all[i]), cfg.min_rho_m)
    if rho >= cfg.repulse_range_m:
        return np.zeros(2)
    mag = cfg.repulse_gain * (1.0 / rho - 1.0 / cfg.repulse_range_m) / rho ** 2
    centre = np.array([(cfg.body_back_m + cfg.body_front_m) / 2, 0.0])
    away = centre - p[i]
    return mag * away / max(float(np.hypot(*away)), 1e-6)


def field_step(goal_base_xy, obstacles_base_xy, stop_m: float, cfg: Field2008Config = Field2008Config(),
               ref_x_m: float = 0.0, max_forward_m: float | None = None) -> FieldCmd:
    """One step toward ``goal_base_xy`` (``base``), repelled by ``obstacles_base_xy`` (N x 2,
    ``base``). The distance is measured from the point ``ref_x_m`` ahead of the base origin (0:
    the base's centre, 1.0 m in the first step; the laser in the second step, 15 cm); done
    once it is within ``stop_m``. ``max_forward_m`` caps the forward travel left (the table
    mode of the second step: not closer to the docked edge)."""
    g = np.asarray(goal_base_xy, dtype=float)[:2]
    rel = g - np.array([ref_x_m, 0.0])
    dist = float(math.hypot(*rel))
    left = dist - stop_m
    if left <= 0.0:
        return FieldCmd(0.0, 0.0, True, "done", max(left, 0.0))
    # attractive: a unit pull of the reference point toward the goal (a conical field), zero once
    # within stop_m (so the reference point, the laser in the second step, ends facing the goal)
    att = cfg.attract_gain * rel / max(dist, 1e-6)
    rep = repulsion(obstacles_base_xy, cfg)
    f = att + rep
    err = math.atan2(f[1], f[0])
    # the goal is behind or beside: turn in place first (a unicycle cannot follow the force sideways)
    w = max(-cfg.max_yaw_rate_radps, min(cfg.max_yaw_rate_radps, cfg.heading_gain * err))
    align = max(0.0, math.cos(err)) ** 2 if abs(err) < cfg.turn_in_place_rad else 0.0
    v = cfg.speed_mps * align * min(1.0, left / cfg.slow_down_m)
    v = max(v, cfg.min_speed_mps * align) if left > 0.0 else 0.0
    if max_forward_m is not None:
        v = min(v, max(0.0, max_forward_m) / cfg.slow_down_m * cfg.speed_mps)
    v = min(v, left / max(cfg.control_dt_s, 1e-3))  # never past the stop in one step
    phase = "turn" if align == 0.0 else "drive"
    return FieldCmd(float(v), float(w), False, phase, float(left), (float(f[0]), float(f[1])))


def line_xy(ranges_m: np.ndarray, angle_min_rad: float, angle_increment_rad: float, laser_in_base: np.ndarray,
            range_min_m: float = 0.1, range_max_m: float = 30.0) -> np.ndarray:
    """A laser line's returns in ``base`` (N x 3, NaN rows for no return), with the line's own
    laser->base transform (4 x 4)."""
    r = np.asarray(ranges_m, dtype=float)
    a = angle_min_rad + angle_increment_rad * np.arange(len(r))
    ok = np.isfinite(r) & (r >= range_min_m) & (r <= range_max_m)
    local = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r), np.ones_like(r)])
    p = (np.asarray(laser_in_base, dtype=float) @ local)[:3].T
    p[~ok] = np.nan
    return p


def edge_range_m(points_base: np.ndarray, laser_xy: tuple[float, float], half_width_m: float) -> float:
    """The closest return ahead of the laser inside the corridor |y| <= ``half_width_m`` (``base``):
    the surface's edge when the level laser is at h2* (002 sec 4.3.1). inf if none."""
    p = np.asarray(points_base, dtype=float).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    dx, dy = p[:, 0] - laser_xy[0], p[:, 1] - laser_xy[1]
    ahead = (dx > 0.0) & (np.abs(p[:, 1]) <= half_width_m)
    if not ahead.any():
        return math.inf
    return float(np.hypot(dx[ahead], dy[ahead]).min())


def edge_heading_rad(edge_base_xy: np.ndarray, viewpoint_xy: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """(heading in ``base`` that faces the edge squarely, rms residual of the line): the normal of
    the least-squares line through the edge points, pointing away from the viewpoint."""
    p = np.asarray(edge_base_xy, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < 2:
        raise ValueError(f"{len(p)} edge points: no edge line")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[-1]
    if float(np.dot(n, c - np.asarray(viewpoint_xy, dtype=float))) < 0:
        n = -n
    rms = float(s[-1] / math.sqrt(len(p))) if len(s) > 1 else 0.0
    return math.atan2(n[1], n[0]), rms


def dock_speed_mps(range_m: float, stop_m: float, cfg: Field2008Config = Field2008Config()) -> float:
    """The docking drive's forward speed: the contact speed until the slow-down band, then
    proportional to what is left, zero once the edge is within ``stop_m`` of the laser."""
    left = range_m - stop_m
    if not math.isfinite(range_m) or left <= 0.0:
        return 0.0
    return float(cfg.dock_speed_mps * min(1.0, max(left / cfg.dock_slow_down_m, cfg.min_speed_mps / cfg.dock_speed_mps)))
