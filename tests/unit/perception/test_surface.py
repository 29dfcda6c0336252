"""Surface detection from the z histogram (001 sec 4.2.1) and the VOI (001 sec 4.2)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.surface import PerceptionError, classify_points, detect_surface, voi_mask

BIN = 0.0025


def _cloud_from_counts(counts_by_bin: dict[int, int], seed: int = 0) -> np.ndarray:
    """Points whose z falls in given 2.5 mm bins (bin i covers [z_i - 1.25 mm, z_i + 1.25 mm])."""
    rng = np.random.default_rng(seed)
    zs = np.concatenate([i * BIN + rng.uniform(-0.001, 0.001, n) for i, n in counts_by_bin.items()])
    xy = rng.uniform(-0.1, 0.1, (len(zs), 2))
    return np.column_stack([xy, zs]).astype(np.float32)


def test_upward_search_stops_at_first_bin_below_nmax_over_5():
    # bin_max = 294 (0.735 m, 100 pts); 295: 50, 296: 21 (>= 20), 297: 19 (< 20) -> stop at 297.
    # Bins below bin_max and an object above the gap must not matter.
    pts = _cloud_from_counts({290: 5, 293: 60, 294: 100, 295: 50, 296: 21, 297: 19, 298: 30, 310: 90})
    s = detect_surface(pts)
    assert s.n_max == 100
    assert s.peak_m == pytest.approx(294 * BIN)
    assert s.height_m == pytest.approx(297 * BIN)
    assert s.top_bound_m == pytest.approx(297.5 * BIN)  # bin 297's points are still surface
    lab = classify_points(pts, s)
    z = pts[:, 2]
    assert np.all(lab[z > 0.74375] == 1) and np.sum(lab == 1) == 30 + 90
    assert np.all(lab[(z > 0.73) & (z < 0.7437)] == 0)


def test_threshold_is_strictly_less_than_a_fifth():
    # 296 has exactly n_max/5 = 20 points: it is still surface, the search goes on to 297.
    s = detect_surface(_cloud_from_counts({294: 100, 295: 40, 296: 20, 297: 3}))
    assert s.height_m == pytest.approx(297 * BIN)


def test_bottom_split_for_fig6():
    s = detect_surface(_cloud_from_counts({280: 50, 290: 3, 292: 10, 293: 40, 294: 100, 295: 10}))
    assert s.bottom_m == pytest.approx(292 * BIN)  # first bin below bin_max with < 20 points
    assert s.height_m == pytest.approx(295 * BIN)


def test_table1_surfaces_heights(table1_scans):
    """Height on the 12 surfaces of 001 Table 1 from simulated grasp scans (UTM-30LX noise)."""
    errors = []
    for h, sim in table1_scans:
        p = sim.points_base
        s = detect_surface(p[voi_mask(p, (0.40, 0.0, h + 0.02))])
        errors.append(s.height_m - h)
    errors = np.array(errors)
    assert np.all(np.abs(errors) <= 0.010), errors  # within 4 bins of the truth on every surface
    assert np.all(errors > 0)  # the estimate is the top of the surface's noise band, above the mean
    # 001 sec 5.1 reports 7.1 mm mean absolute error; with 10 mm range noise this synthetic
    # scan gives ~7.5 mm (the n_max/5 cut sits ~2 sigma_z above the mean). Bound it loosely
    # here; the paper's figure is the sim-scan acceptance test's job.
    assert np.mean(np.abs(errors)) <= 0.009


def test_voi_mask_is_a_box_around_the_point():
    pts = np.array([[0.0, 0.0, 0.0], [0.19, -0.19, 0.19], [0.21, 0, 0], [0, 0.21, 0], [0, 0, -0.21]], np.float32)
    np.testing.assert_array_equal(voi_mask(pts, (0, 0, 0)), [True, True, False, False, False])


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.full((100, 3), np.nan), np.zeros((100, 2)),
                                 np.zeros((100, 3), dtype=np.int32)])
def test_bad_clouds_are_refused(bad):
    with pytest.raises(PerceptionError):
        detect_surface(bad)


@pytest.mark.parametrize("offset_bins,expected_mm", [(0.0, 5.0), (0.2, 4.5), (0.5, 6.25), (-0.4, 6.0)])
def test_the_papers_z_top_sits_two_bins_above_a_surface_on_the_bin_grid(offset_bins, expected_mm):
    """Why every Table 1 height read exactly +5.0 mm (issue 13): the paper's rule, not a bin-edge bug.
    With sigma_z ~ 2.2 mm (the sourced laser on the grasp scan) the count drops below n_max/5 at
    sqrt(2 ln 5) sigma_z = 3.9 mm above the mean, so z_top is the first bin centre past it: for a
    surface whose true height is a bin centre (the Table 1 heights are multiples of 2.5 mm) that is
    exactly 2 bins up; off the grid the same rule reads 4.5-6.5 mm high (whichever bin centre is the
    first past the crossing, and bin_max itself is up to half a bin off the mean)."""
    rng = np.random.default_rng(4)
    h = 0.700 + offset_bins * BIN
    z = h + rng.normal(0.0, 0.0022, 200_000)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, (len(z), 2)), z]).astype(np.float32)
    s = detect_surface(pts)
    assert (s.height_m - h) * 1000 == pytest.approx(expected_mm, abs=0.01)
