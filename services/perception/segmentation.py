"""Segmenting the objects that sit on the flat surface (001 sec 4.2.2).

Points at or below the surface top are removed first (without that step every object would be
joined through the surface). The rest go into a 3D occupancy grid of 1 x 1 x 0.25 cm cells,
whose 26-connected components are the objects (comparable to agglomerative clustering). An
object is rejected when its length along its direction of maximum variance is below 1 cm
(noise from the surface) or above 50 cm (too large to grasp). The 1 cm grid is also why two
objects 1 cm apart merge while 2 cm apart stay two (001 Fig. 15).

Not in the paper (``SegmentationConfig.noise_filter``, default ``column_fraction``; ``none`` is
the literal 001): the 1 cm length test does not reject the surface's own range-noise tail, whose
returns above the top bin join into 1-5 cm components on a bare floor. Only the returns of 1 cm
(x, y) columns whose returns are mostly above the surface, and of their neighbours (the object's
edges), go into the grid (`_object_columns`): an object hides the surface under it, the noise
tail is a few % of a column.

Everything is vectorised (one bincount pass for the moments, one batched eigh) so that surface
+ segmentation + grasp feature run in a few ms on a 64k-point cloud (see bench.py).

    python -m eval.bench.perception --json
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from services.perception.config import SegmentationConfig
from services.perception.surface import PerceptionError, SurfaceResult, check_points

_STRUCTURE_26 = np.ones((3, 3, 3), dtype=bool)
_MAX_GRID_CELLS = 20_000_000


@dataclass(frozen=True)
class SegmentedObject:
    """One object above the surface: its points, centroid and principal axis (001 sec 4.2.2)."""

    index: np.ndarray  # int64[K], indices into the input cloud
    centroid_base: np.ndarray  # float64[3]
    major_axis_base: np.ndarray  # float64[3], unit, direction of maximum variance
    length_m: float  # extent along the major axis
    n_cells: int


@dataclass(frozen=True)
class SegmentationResult:
    """Per-point labels (-1 = surface/below/rejected, k = objects[k]) and the kept objects."""

    labels: np.ndarray  # int32[M]
    objects: list[SegmentedObject]
    n_components: int  # before the 1 cm / 50 cm length filter
    rejected_lengths_m: np.ndarray  # float64[n_components - len(objects)]


def segment_objects(points_base: np.ndarray, surface: SurfaceResult,
                    config: SegmentationConfig = SegmentationConfig()) -> SegmentationResult:
    """Objects above the surface as 26-connected components of a 1x1x0.25 cm grid (001 sec 4.2.2).

    points_base: the points of the VOI (the caller crops; see surface.voi_mask).
    """
    pts = check_points(points_base)
    labels_out = np.full(len(pts), -1, dtype=np.int32)
    above = pts[:, 2] > surface.top_bound_m
    if config.noise_filter == "column_fraction":
        above &= _object_columns(pts, above, config)
    above_idx = np.nonzero(above)[0]
    empty = SegmentationResult(labels_out, [], 0, np.zeros(0))
    if above_idx.size == 0:
        return empty
    p = pts[above_idx].astype(np.float64)
    cell = np.array([config.cell_xy_m, config.cell_xy_m, config.cell_z_m])
    ijk = np.floor(p / cell).astype(np.int64)
    ijk -= ijk.min(axis=0)
    shape = ijk.max(axis=0) + 1
    if int(np.prod(shape)) > _MAX_GRID_CELLS:
        raise PerceptionError(f"occupancy grid {tuple(shape)} too large: crop the cloud to a VOI first")
    grid = np.zeros(tuple(shape), dtype=bool)
    grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    lab_grid, n = ndimage.label(grid, structure=_STRUCTURE_26)
    if n == 0:
        return empty
    lab = lab_grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] - 1  # 0..n-1
    n_cells = np.bincount(lab_grid.ravel(), minlength=n + 1)[1:]

    # Moments per component in one pass, then a batched eigen-decomposition.
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    mean = np.stack([np.bincount(lab, p[:, k], minlength=n) for k in range(3)], axis=1) / cnt[:, None]
    d = p - mean[lab]
    cov = np.empty((n, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            v = np.bincount(lab, d[:, a] * d[:, b], minlength=n) / cnt
            cov[:, a, b] = v
            cov[:, b, a] = v
    _, vecs = np.linalg.eigh(cov)
    axis = vecs[:, :, 2]  # eigenvector of the largest eigenvalue
    proj = np.einsum("ij,ij->i", d, axis[lab])
    order = np.argsort(lab, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(cnt.astype(np.int64))])
    sp = proj[order]
    pmax = np.maximum.reduceat(sp, bounds[:-1])
    pmin = np.minimum.reduceat(sp, bounds[:-1])
    length = pmax - pmin

    keep = (length >= config.min_length_m) & (length <= config.max_length_m)
    objects: list[SegmentedObject] = []
    sorted_idx = above_idx[order]
    for k in np.nonzero(keep)[0]:
        idx = sorted_idx[bounds[k]:bounds[k + 1]]
        labels_out[idx] = len(objects)
        objects.append(SegmentedObject(idx, mean[k].copy(), axis[k].copy(), float(length[k]), int(n_cells[k])))
    return SegmentationResult(labels_out, objects, int(n), length[~keep].copy())


def _object_columns(pts: np.ndarray, above: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    """Per return: whether its 1 cm (x, y) column is an object's. An object on the surface hides
    the surface under it, so its columns' returns are nearly all above the surface; the surface's
    range-noise tail is a few % of a column's returns. An object column has at least
    ``min_above_fraction`` of its returns (and two or more) above the surface; the columns next to
    one are its edges (a front face shares its column with the surface just before it)."""
    cxy = np.floor(pts[:, :2].astype(np.float64) / config.cell_xy_m).astype(np.int64)
    cxy -= cxy.min(axis=0)
    shape = (int(cxy[:, 0].max()) + 1, int(cxy[:, 1].max()) + 1)
    total = np.zeros(shape)
    up = np.zeros(shape)
    np.add.at(total, (cxy[:, 0], cxy[:, 1]), 1.0)
    np.add.at(up, (cxy[:, 0], cxy[:, 1]), above.astype(np.float64))
    obj = (up >= 2) & (up >= config.min_above_fraction * total)
    obj = ndimage.binary_dilation(obj, structure=np.ones((5, 5), dtype=bool))
    return obj[cxy[:, 0], cxy[:, 1]]


def closest_object(objects: list[SegmentedObject], points_base: np.ndarray,
                   click_base: np.ndarray) -> int | None:
    """Index of the object with a point closest (3D) to the user-selected location (001 sec 4.3.3)."""
    if not objects:
        return None
    c = np.asarray(click_base, dtype=np.float64)
    dists = [float(np.min(np.linalg.norm(points_base[o.index] - c, axis=1))) for o in objects]
    return int(np.argmin(dists))
