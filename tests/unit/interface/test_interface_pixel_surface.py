"""A pixel's ray on a grazingly scanned table top: the first-surface plane (the default) finds
the true point; the nearest return in the cone (the touch-screen rule, kept selectable) falls short."""

from __future__ import annotations

import numpy as np

from services.interface.geometry import nearest_return_along_ray, surface_hit_along_ray


def _table_rows(h: float = 0.715) -> np.ndarray:
    # scan rows 12 cm apart along x (grazing incidence), 7 mm between beams along y
    xs = np.arange(1.2, 2.3, 0.12)
    ys = np.arange(-0.4, 0.4, 0.007)
    gx, gy = np.meshgrid(xs, ys)
    table = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, h)])
    floor = np.column_stack([np.full(200, 3.3), np.linspace(-0.5, 0.5, 200), np.zeros(200)])  # behind the table
    return np.concatenate([table, floor])


def test_plane_hit_is_on_the_true_point_and_nearest_is_short():
    pts = _table_rows()
    origin = np.array([0.02, 0.0, 1.45])
    target = np.array([1.75, -0.05, 0.715])
    d = (target - origin) / np.linalg.norm(target - origin)
    hit = surface_hit_along_ray(origin, d, pts, 0.03, 0.2)
    assert hit is not None and np.linalg.norm(hit.point_base - target) < 0.01
    near = nearest_return_along_ray(origin, d, pts, 0.03)
    assert near is not None and abs(near[0][2] - 0.715) < 1e-9, "the nearest is on the table too..."
    assert np.linalg.norm(near[0] - target) > 0.03, "...but short of the true point"


def test_single_return_falls_back_to_it_and_no_return_is_none():
    origin = np.zeros(3)
    d = np.array([1.0, 0.0, 0.0])
    one = np.array([[2.0, 0.001, 0.0]])
    hit = surface_hit_along_ray(origin, d, one, 0.03, 0.2)
    assert hit is not None and np.allclose(hit.point_base, one[0])
    assert surface_hit_along_ray(origin, d, np.array([[0.0, 2.0, 0.0]]), 0.03, 0.2) is None
