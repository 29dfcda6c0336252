"""Veil points of a scan: mixed pixels seen along the beam behind an edge (not in the papers).

Where a beam's footprint straddles an object's edge and what lies behind it, a laser range
finder returns a range between the two (the UTM-30LX's main error near edges, Kneip et al.
2009): a trail of points along the beam, behind the object's far edge, at heights between its
top and the surface. The grasp scan's row averaging (the lines of a 0.3 deg row are averaged)
makes the same trail from a row whose lines fall on either side of the edge. They sit above the surface, so the segmentation keeps them as the object's
own, and 001's top-down binary image (sec 4.4.2) counts each of their 1 cm cells as much as a
cell of the object: its centroid moves away from the robot (`elle bench grasp-point`, 25 objects
on a table and on the floor: the grasp point's median distance from the object's centre 2.1 cm
with them, 0.8 cm without; a pill bottle's 4-5 cm, past its own 2 cm radius, 0.2-0.8 cm without),
or a cup measures wider than the gripper and is grasped at its rim. Only the grasp feature leaves
them out (`pipeline.plan_grasp`): for the overhead check they stay the object's own.

The test is ROS laser_filters' ScanShadowsFilter's: two returns whose connecting line is within
``min_angle`` of the beam (seen more obliquely than 90 deg - ``min_angle`` from the surface
normal) are a veil, and the farther of the two is dropped (the object's edge, the nearer one,
stays). Pairs are taken ``neighbour_px`` pixels apart in the scan's range image, along a line
(the beams) and across lines (the tilt rows): adjacent pixels of the grasp scan lie ~3 mm apart
at 0.5 m, less than the range noise of the averaged rows (~5 mm), so adjacent pairs on a plain
surface look like veils (a third of an object's returns dropped, measured); 3 pixels apart
(~8 mm) they do not.

    python -c "from services.perception.veil import veil_mask; help(veil_mask)"
"""

from __future__ import annotations

import math

import numpy as np

from services.perception.scan import Scan


def veil_mask(scan: Scan, min_angle_rad: float = math.radians(10.0), neighbour_px: int = 3) -> np.ndarray:
    """bool[M] over ``scan.points_base``: the returns that are the farther point of a pair, ``neighbour_px``
    pixels apart in the range image (along a row or a column), whose connecting line makes less
    than ``min_angle_rad`` with the beam of the nearer one (or more than pi - that)."""
    if neighbour_px < 1:
        raise ValueError(f"neighbour_px must be >= 1, not {neighbour_px}")
    if not 0.0 < min_angle_rad < math.pi / 2:
        raise ValueError(f"min_angle_rad must be in (0, pi/2), not {min_angle_rad}")
    rows, cols = scan.range_image_m.shape
    pts = np.full((rows, cols, 3), np.nan)
    rng = np.full((rows, cols), np.nan)
    r, c = scan.point_row.astype(np.int64), scan.point_col.astype(np.int64)
    pts[r, c] = np.asarray(scan.points_base, np.float64)
    origin = np.asarray(scan.row_transforms, np.float64)[:, :3, 3]           # the laser, per row
    rng[r, c] = np.linalg.norm(pts[r, c] - origin[r], axis=1)
    org = np.broadcast_to(origin[:, None, :], pts.shape)
    veil = np.zeros((rows, cols), dtype=bool)
    cos_lim = math.cos(min_angle_rad)
    k = neighbour_px
    for axis in (0, 1):
        if pts.shape[axis] <= k:
            continue
        a = (slice(None, -k), slice(None)) if axis == 0 else (slice(None), slice(None, -k))
        b = (slice(k, None), slice(None)) if axis == 0 else (slice(None), slice(k, None))
        r1, r2 = rng[a], rng[b]
        near_first = r1 <= r2
        p_near = np.where(near_first[..., None], pts[a], pts[b])
        p_far = np.where(near_first[..., None], pts[b], pts[a])
        o_near = np.where(near_first[..., None], org[a], org[b])
        w = p_far - p_near                       # nearer -> farther return
        u = p_near - o_near                      # the nearer one's beam
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("...i,...i", w, u) / (np.linalg.norm(w, axis=-1) * np.linalg.norm(u, axis=-1))
        pair = np.isfinite(r1) & np.isfinite(r2) & (np.abs(cos) > cos_lim)
        veil[b] |= pair & near_first
        veil[a] |= pair & ~near_first
    return veil[r, c]
