"""The 2008 robot's surface-edge detection and 2D-scan object locator (002 sec 4.2, 4.2.1).

The 2008 El-E lifted a level URG laser with the zenither from 2 cm to 92 cm, so a 3D scan
l(theta, z) has one horizontal line per height. Its lines never see a table top, only its edge,
so surfaces are found from the edge (002 sec 4.2.1):

- every line is split into connected components (consecutive points within 3 cm): each one
  is a hypothesis h = (theta_start, theta_end, z);
- f_z = min(max(dl/dz, 0), 0.5 m) (Eq. 2) -- the free space gained between this line and the
  next one up, here the range difference between consecutive lines (which is why it is
  clipped in metres) -- integrated over the hypothesis' angles: F_z (Eq. 3), normalised by its
  maximum over H;
- f_theta = 1 - |d2l/dtheta2| / K (Eq. 4, 5; K the maximum over the scan), integrated: F_theta;
- f_p = max over the hypothesis' points of N(point; p_l, Sigma), Sigma = (20 cm)^2 I (Eq. 6);
- h* = argmax r_mu^2 F_z F_theta f_p (Eq. 1), r_mu the mean range of the hypothesis.

Two passes (002 sec 4.2.1): a fast sweep over the full travel gives h1*, a slow sweep over
h1* +- 5 cm gives h2*. `two_pass_surface` runs both through a callback that performs a sweep,
so the same code drives the sim, the robot or a test.

The object locator (002 sec 4.2): components of a 2D scan, the too small and too large removed,
weighted by N(p_l, sigma); the centroid of the heaviest one is the object.

    python -c "from services.perception.sweep2008 import plan_refine_sweep; print(plan_refine_sweep(0.70))"
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from services.perception.classifiers import scan_components
from services.perception.config import Sweep2008Config
from services.perception.surface import PerceptionError


@dataclass(frozen=True)
class Hypothesis:
    row: int
    col_start: int
    col_end: int  # inclusive
    height_m: float
    r_mu_m: float
    F_z: float  # normalised over H
    F_theta: float
    f_p: float
    score: float


@dataclass(frozen=True)
class SweepResult:
    """The best surface-edge hypothesis of one sweep (002 Eq. 1)."""

    height_m: float
    best: Hypothesis
    hypotheses: list[Hypothesis]
    edge_points_base: np.ndarray  # float64[K, 3], the best hypothesis' points


def sweep_points(range_image_m: np.ndarray, heights_m: np.ndarray, beam_angles_rad: np.ndarray,
                 laser_x_m: float = 0.0) -> np.ndarray:
    """L(theta, r, z): every reading of a level-laser sweep in `base`, float64[K, J, 3]."""
    r = np.asarray(range_image_m, dtype=np.float64)
    a = np.asarray(beam_angles_rad, dtype=np.float64)[None, :]
    z = np.broadcast_to(np.asarray(heights_m, dtype=np.float64)[:, None], r.shape)
    return np.stack([laser_x_m + r * np.cos(a), r * np.sin(a), z], axis=-1)


def surface_hypotheses(range_image_m: np.ndarray, heights_m: np.ndarray, beam_angles_rad: np.ndarray,
                       click_base: np.ndarray, config: Sweep2008Config = Sweep2008Config(),
                       max_range_m: float = 5.6, laser_x_m: float = 0.0) -> SweepResult:
    """Score every hypothesis of a zenither sweep by Eq. 1-6 and return the best (002 sec 4.2.1).

    range_image_m: float[K, J], row k taken at heights_m[k] (ascending), column j at
    beam_angles_rad[j]; NaN/inf = no return (a dropout), which makes no point and no derivative.
    """
    l_raw = np.asarray(range_image_m, dtype=np.float64)
    h = np.asarray(heights_m, dtype=np.float64)
    ang = np.asarray(beam_angles_rad, dtype=np.float64)
    if l_raw.ndim != 2 or l_raw.shape[0] < 2 or l_raw.shape[1] < 3:
        raise PerceptionError(f"sweep must be [>=2 heights, >=3 beams], got {l_raw.shape}")
    if h.shape != (l_raw.shape[0],) or ang.shape != (l_raw.shape[1],):
        raise PerceptionError("heights and beam angles must match the range image")
    if np.any(np.diff(h) <= 0):
        raise PerceptionError("sweep heights must increase")
    valid = np.isfinite(l_raw) & (l_raw > 0) & (l_raw < max_range_m)
    l = np.where(valid, l_raw, max_range_m)
    dtheta = float(np.mean(np.abs(np.diff(ang))))

    # Derivatives only between valid readings: a dropout is missing data, not a step.
    f_z = np.zeros_like(l)
    f_z[:-1] = np.where(valid[1:] & valid[:-1], np.clip(l[1:] - l[:-1], 0.0, config.fz_clip_m), 0.0)  # Eq. 2
    d2 = np.zeros_like(l)
    ok2 = valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]
    d2[:, 1:-1] = np.where(ok2, np.abs(l[:, 2:] - 2 * l[:, 1:-1] + l[:, :-2]), 0.0)
    k_norm = float(d2.max()) if d2.max() > 0 else 1.0  # Eq. 5
    f_theta = 1.0 - d2 / k_norm  # Eq. 4

    pts = sweep_points(l, h, ang, laser_x_m)
    c = np.asarray(click_base, dtype=np.float64)
    s2 = config.click_sigma_m ** 2
    norm = 1.0 / ((2 * math.pi * s2) ** 1.5)
    gauss = norm * np.exp(-0.5 * np.sum((pts - c) ** 2, axis=-1) / s2)  # N(L; p_l, Sigma)

    raw: list[tuple[int, int, int, float, float, float, float]] = []
    for k in range(l.shape[0]):
        xy = np.where(valid[k][:, None], pts[k, :, :2], np.nan)
        for run in scan_components(xy, config.component_gap_m):
            if len(run) < config.min_component_points:
                continue
            j0, j1 = int(run[0]), int(run[-1])
            F_z = float(f_z[k, run].sum() * dtheta)  # Eq. 3
            F_t = float(f_theta[k, run].sum() * dtheta)
            f_p = float(gauss[k, run].max())  # Eq. 6
            raw.append((k, j0, j1, float(l[k, run].mean()), F_z, F_t, f_p))
    if not raw:
        raise PerceptionError("no surface hypotheses in the sweep")
    fz_max = max(r[4] for r in raw)
    fz_max = fz_max if fz_max > 0 else 1.0
    hyps = [Hypothesis(k, j0, j1, float(h[k]), r_mu, F_z / fz_max, F_t, f_p,
                       r_mu ** 2 * (F_z / fz_max) * F_t * f_p)
            for (k, j0, j1, r_mu, F_z, F_t, f_p) in raw]
    best = max(hyps, key=lambda x: x.score)
    edge = pts[best.row, best.col_start:best.col_end + 1]
    edge = edge[valid[best.row, best.col_start:best.col_end + 1]]
    return SweepResult(best.height_m, best, hyps, edge)


def plan_refine_sweep(h1_m: float, config: Sweep2008Config = Sweep2008Config(),
                      travel_m: tuple[float, float] = (0.02, 0.92)) -> tuple[float, float, float]:
    """The slow second pass over [h1* - 5 cm, h1* + 5 cm], clipped to the travel (002 4.2.1)."""
    lo = max(travel_m[0], h1_m - config.refine_half_window_m)
    hi = min(travel_m[1], h1_m + config.refine_half_window_m)
    return lo, hi, config.slow_speed_m_s


SweepFn = Callable[[float, float, float], tuple[np.ndarray, np.ndarray]]
"""(start_m, end_m, speed_m_s) -> (range_image_m [K, J], heights_m [K]): performs a sweep."""


def two_pass_surface(sweep: SweepFn, beam_angles_rad: np.ndarray, click_base: np.ndarray,
                     config: Sweep2008Config = Sweep2008Config(), travel_m: tuple[float, float] = (0.02, 0.92),
                     max_range_m: float = 5.6) -> tuple[SweepResult, SweepResult]:
    """Fast full sweep -> h1*, slow sweep over h1* +- 5 cm -> h2* (002 sec 4.2.1)."""
    img1, h1 = sweep(travel_m[0], travel_m[1], config.fast_speed_m_s)
    first = surface_hypotheses(img1, h1, beam_angles_rad, click_base, config, max_range_m)
    lo, hi, speed = plan_refine_sweep(first.height_m, config, travel_m)
    img2, h2 = sweep(lo, hi, speed)
    second = surface_hypotheses(img2, h2, beam_angles_rad, click_base, config, max_range_m)
    return first, second


@dataclass(frozen=True)
class LocatedObject:
    found: bool
    centroid_xy: np.ndarray | None
    index: np.ndarray | None
    weight: float


def locate_object_2d(scan_xy: np.ndarray, click_xy: np.ndarray,
                     config: Sweep2008Config = Sweep2008Config()) -> LocatedObject:
    """2D-scan object locator: components weighted by N(p_l, sigma) (002 sec 4.2).

    Run at every scan while driving, it re-anchors the attractive field on the object.
    """
    c = np.asarray(click_xy, dtype=np.float64)[:2]
    xy = np.asarray(scan_xy, dtype=np.float64).reshape(-1, 2)
    s2 = config.object_sigma_m ** 2
    best: LocatedObject = LocatedObject(False, None, None, 0.0)
    for run in scan_components(xy, config.component_gap_m):
        pts = xy[run]
        size = float(np.hypot(*np.ptp(pts, axis=0))) if len(pts) > 1 else 0.0
        if size < config.object_min_size_m or size > config.object_max_size_m:
            continue
        cen = pts.mean(axis=0)
        w = math.exp(-0.5 * float(np.sum((cen - c) ** 2)) / s2) / (2 * math.pi * s2)
        if w > best.weight:
            best = LocatedObject(True, cen, run, w)
    return best
