"""The veil filter (services.perception.veil) on a synthetic grasp scan with mixed pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eval.synthetic import cast_rays, floor_box, object_box, tilt_laser_in_base
from services.perception.config import GRASP_SCAN, LaserConfig, PerceptionConfig
from services.perception.grasp import grasp_feature
from services.perception.pipeline import plan_grasp
from services.perception.scan import assemble_scan, plan_tilt_scan
from services.perception.veil import veil_mask

BOX_XY = (0.45, 0.0)
BOX_SIZE = (0.04, 0.04, 0.08)   # a pill bottle's size: 4 cm wide, 8 cm tall


def _scan(mixed: bool, seed: int = 0, sigma_m: float = 0.005):
    """The grasp scan of a 4 x 4 x 8 cm box on the floor, the laser 0.2 m up. The scan's own row
    averaging (2.4 lines a row) already blends the ranges of a row whose lines fall on either side
    of the box's far edge (~20 veil points with no noise at all); ``mixed`` adds the sensor's: the
    two lines after each beam leaves the far edge return a blend of the box's and the floor's
    ranges (a footprint straddling the edge)."""
    laser = LaserConfig()
    plan = plan_tilt_scan(GRASP_SCAN, laser)
    inc = math.radians(laser.angular_resolution_deg)
    half = math.radians(GRASP_SCAN.hfov_deg) / 2.0
    n_half = int(math.floor(half / inc + 1e-9))
    angles = inc * np.arange(-n_half, n_half + 1)
    tfs = np.stack([tilt_laser_in_base(0.2, float(t), 0.0) for t in plan.tilt_of_line_rad])
    local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    dirs = np.einsum("lij,nj->lni", tfs[:, :3, :3], local).reshape(-1, 3)
    origins = np.repeat(tfs[:, :3, 3], len(angles), axis=0)
    boxes = [floor_box(), object_box(BOX_XY, BOX_SIZE, 0.0, "box")]
    r, idx = cast_rays(origins, dirs, boxes, laser.range_max_m)
    r, idx = r.reshape(plan.n_lines, -1), idx.reshape(plan.n_lines, -1)
    if mixed:
        out = r.copy()
        for col in range(r.shape[1]):
            for line in range(1, r.shape[0]):
                for lag, w in ((1, 0.35), (2, 0.7)):   # the blend moves toward the floor's range
                    prev = line - lag
                    if prev >= 0 and idx[prev, col] == 1 and idx[line, col] == 0 and all(
                            idx[k, col] == 0 for k in range(prev + 1, line + 1)):
                        out[line, col] = (1 - w) * r[prev, col] + w * r[line, col]
        r = out
    r = r + np.random.default_rng(seed).normal(0.0, sigma_m, r.shape)
    return assemble_scan(r, float(angles[0]), inc, tfs, 2 * half, plan.row_of_line, plan.average,
                         laser.range_min_m, laser.range_max_m)


def _box_and_veil(scan):
    p = scan.points_base
    above = p[:, 2] > 0.012
    inside = (np.abs(p[:, 0] - BOX_XY[0]) <= BOX_SIZE[0] / 2 + 0.01) & (np.abs(p[:, 1] - BOX_XY[1]) <= BOX_SIZE[1] / 2 + 0.01)
    return above & inside, above & ~inside


def test_mixed_pixels_behind_the_far_edge_are_veil_and_the_box_is_not():
    scan = _scan(mixed=True)
    box, trail = _box_and_veil(scan)
    assert trail.sum() > 20, "the synthetic scan must have a veil behind the box"
    v = veil_mask(scan)
    assert v.shape == (len(scan.points_base),)
    assert v[trail].mean() > 0.8, f"{v[trail].mean():.0%} of the veil flagged"
    assert v[box].mean() < 0.1, f"{v[box].mean():.0%} of the box's own returns flagged"


def test_adjacent_pixels_take_noise_for_a_veil():
    """Why the pair is 3 pixels apart: adjacent pixels (~3 mm apart) are closer than the range noise."""
    scan = _scan(mixed=False)
    box, _ = _box_and_veil(scan)
    assert veil_mask(scan, neighbour_px=1)[box].mean() > 2 * veil_mask(scan, neighbour_px=3)[box].mean()


def test_the_grasp_point_without_the_veil_is_back_on_the_box():
    scan = _scan(mixed=True)
    box, trail = _box_and_veil(scan)
    obj = box | trail
    v = veil_mask(scan)
    with_veil = grasp_feature(scan.points_base[obj], (0.0, 0.0))
    without = grasp_feature(scan.points_base[obj & ~v], (0.0, 0.0))
    err = lambda f: float(np.hypot(*(f.position_base[:2] - BOX_XY)))  # noqa: E731
    assert err(with_veil) > 0.01 and err(without) < err(with_veil) / 2, (err(with_veil), err(without))


@pytest.mark.parametrize("mode", ["none", "shadows"])
def test_plan_grasp_uses_the_veil_only_when_configured(mode):
    scan = _scan(mixed=True)
    v = veil_mask(scan)
    cfg = PerceptionConfig()
    cfg = cfg.model_copy(update={"grasp": cfg.grasp.model_copy(update={"veil_filter": mode})})
    click = np.array([BOX_XY[0], BOX_XY[1], 0.04])
    plan = plan_grasp(scan.points_base, click, (0.0, 0.0), cfg, veil_base=v)
    target = plan.scene.target_mask()
    pts = scan.points_base[target & ~v] if mode == "shadows" else scan.points_base[target]
    np.testing.assert_allclose(plan.feature.position_base, grasp_feature(pts, (0.0, 0.0), cfg.grasp).position_base)


def test_bad_arguments_are_refused():
    scan = _scan(mixed=False)
    with pytest.raises(ValueError):
        veil_mask(scan, neighbour_px=0)
    with pytest.raises(ValueError):
        veil_mask(scan, min_angle_rad=math.radians(95))

