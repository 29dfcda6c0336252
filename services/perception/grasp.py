"""How to grasp, whether to grasp, and where to place (001 sec 4.4.2, 4.4.3, 4.5).

- `grasp_feature` (4.4.2): a 1 cm top-down binary image of the segmented object (a virtual
  orthographic camera looking down, the gripper's view), its centroid, axes and variances. An
  object narrower than the 12 cm gripper opening along its minimum-variance axis is grasped at
  the centroid with the fingers perpendicular to the maximum-variance axis; a wider one at a
  raised point: among the points less than 5 mm below the highest, the one closest to the
  manipulator, with the fingers along centroid -> point. The size along the minimum-variance
  axis is sqrt(12 * that variance) (a uniform bar's width), see `grasp_feature`.
- `flat_surface_check` (4.4.3): points within +-10 cm of z_top on a 2D grid of the VOI's
  cross-section; a flat surface occupies more than 1/4 of the cells.
- `overhead_collision_check` (4.4.3): the cuboid the arm sweeps (20 cm wide, grasp distance
  + 10 cm long, up to the manipulator's max height from the robot description) must be empty:
  no 26-connected cluster of occupied 1 cm cells with the returns of a real obstacle
  (`min_obstacle_returns`, 5); stray returns do not veto.
- Flat check evidence: > 1/4 of the 400 2 cm cells must hold a return in the band, so a few
  dozen stray returns can neither make a wall flat nor a table not flat.
- `placement_target` (4.5): a location less than 10 cm behind the front edge is moved to 10 cm.

Finger orientation convention: `finger_axis_yaw_rad` is the yaw, in `base`, of the line
through the two fingers (the closing direction), in [-pi/2, pi/2).

    python -c "from services.perception.grasp import grasp_feature; import numpy as np; print(grasp_feature(np.random.default_rng(0).uniform([0.3,-0.1,0.7],[0.34,0.1,0.72],(500,3)), (0.0, 0.0)))"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.perception.config import GraspConfig, VoiConfig
from services.perception.surface import PerceptionError, check_points


def _wrap_half_turn(yaw: float) -> float:
    """An undirected line's yaw in [-pi/2, pi/2)."""
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


@dataclass(frozen=True)
class GraspFeature:
    """The overhead grasp's parameters (001 sec 4.4.2): 2D position, 1D orientation."""

    rule: str  # "centroid" or "raised_point"
    position_base: np.ndarray  # float64[3]: x, y of the grasp; z of the top of the object there
    finger_axis_yaw_rad: float
    centroid_xy: np.ndarray  # float64[2], of the binary image
    major_axis_xy: np.ndarray  # float64[2], unit, direction of maximum variance
    minor_axis_xy: np.ndarray
    variance_major_m2: float
    variance_minor_m2: float
    width_minor_m: float  # sqrt(12 var_minor + cell^2): the size compared with the gripper
    extent_minor_m: float  # extreme extent of the image along the minor axis (for reference)
    image: np.ndarray  # bool[nx, ny], the 1 cm image the features come from (`image_min_cell_fraction`)
    image_origin_xy: np.ndarray  # float64[2], lower corner of cell [0, 0]
    returns_image: np.ndarray  # bool[nx, ny], 001's binary image: every cell with a return (the footprint)


def grasp_feature(object_points_base: np.ndarray, manipulator_xy: tuple[float, float] | np.ndarray,
                  config: GraspConfig = GraspConfig()) -> GraspFeature:
    """Grasp position and finger orientation from a segmented object (001 sec 4.4.2)."""
    pts = check_points(object_points_base, "object_points_base").astype(np.float64)
    if len(pts) == 0:
        raise PerceptionError("no object points to grasp")
    cell = config.image_cell_m
    ij = np.floor(pts[:, :2] / cell).astype(np.int64)
    lo = ij.min(axis=0)
    ij -= lo
    shape = ij.max(axis=0) + 1
    counts = np.zeros(tuple(shape), dtype=np.int64)
    np.add.at(counts, (ij[:, 0], ij[:, 1]), 1)
    returns_image = counts > 0
    image = returns_image
    if config.image_min_cell_fraction > 0:  # not in the paper: cells holding only a few spilled returns are empty
        image = counts >= max(1.0, config.image_min_cell_fraction * float(np.median(counts[returns_image])))
    occ = np.argwhere(image)
    origin = lo * cell
    centres = origin + (occ + 0.5) * cell
    centroid = centres.mean(axis=0)
    d = centres - centroid
    cov = d.T @ d / len(d)
    vals, vecs = np.linalg.eigh(cov)
    major, minor = vecs[:, 1], vecs[:, 0]
    proj = d @ minor
    extent_minor = float(proj.max() - proj.min() + cell)
    # "size along the direction of minimum variance", from that variance (the paper's feature
    # list: "if the object's minimum variance is greater than a threshold"): the width of a
    # uniform bar with this variance, sqrt(12 var). Unlike the extreme extent it is not set by
    # one stray laser return attached to the object.
    width_minor = float(math.sqrt(12.0 * max(vals[0], 0.0) + cell * cell))

    if width_minor < config.gripper_opening_m:
        rule = "centroid"
        near = np.linalg.norm(pts[:, :2] - centroid, axis=1) <= cell
        top = float(pts[near, 2].max()) if near.any() else float(pts[:, 2].max())
        position = np.array([centroid[0], centroid[1], top])
        yaw = math.atan2(minor[1], minor[0])
    else:
        rule = "raised_point"
        z_max = pts[:, 2].max()
        cand = pts[pts[:, 2] >= z_max - config.raised_band_m]
        m = np.asarray(manipulator_xy, dtype=np.float64)
        best = cand[np.argmin(np.linalg.norm(cand[:, :2] - m, axis=1))]
        position = best.copy()
        v = best[:2] - centroid
        yaw = math.atan2(v[1], v[0]) if np.hypot(*v) > 1e-9 else math.atan2(minor[1], minor[0])
    return GraspFeature(
        rule=rule,
        position_base=position,
        finger_axis_yaw_rad=_wrap_half_turn(yaw),
        centroid_xy=centroid,
        major_axis_xy=major,
        minor_axis_xy=minor,
        variance_major_m2=float(vals[1]),
        variance_minor_m2=float(vals[0]),
        width_minor_m=width_minor,
        extent_minor_m=extent_minor,
        image=image,
        image_origin_xy=origin,
        returns_image=returns_image,
    )


@dataclass(frozen=True)
class FlatSurfaceResult:
    """001 sec 4.4.3: is there a flat surface at the click?"""

    is_flat: bool
    occupied_fraction: float
    grid: np.ndarray  # bool[nx, ny] over the VOI cross-section


def flat_surface_check(points_base: np.ndarray, click_base: np.ndarray, z_top_m: float,
                       voi: VoiConfig = VoiConfig(), config: GraspConfig = GraspConfig()) -> FlatSurfaceResult:
    """Occupancy of the VOI cross-section by points in [z_top-0.1, z_top+0.1] > 1/4 (001 sec 4.4.3)."""
    pts = check_points(points_base)
    c = np.asarray(click_base, dtype=np.float64)
    nx = max(1, int(round(2 * voi.half_x_m / config.flat_grid_m)))
    ny = max(1, int(round(2 * voi.half_y_m / config.flat_grid_m)))
    rel = pts[:, :2].astype(np.float64) - (c[:2] - [voi.half_x_m, voi.half_y_m])
    band = np.abs(pts[:, 2] - z_top_m) <= config.flat_band_m
    ij = np.floor(rel[band] / config.flat_grid_m).astype(np.int64)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
    grid = np.zeros((nx, ny), dtype=bool)
    grid[ij[inside, 0], ij[inside, 1]] = True
    frac = float(grid.mean())
    return FlatSurfaceResult(frac > config.flat_fraction, frac, grid)


@dataclass(frozen=True)
class OverheadResult:
    """001 sec 4.4.3 / Fig. 11: the swept cuboid and the points inside it."""

    is_clear: bool
    colliding_index: np.ndarray  # int64[K], indices into the input cloud
    occupied_cells: int
    corners_base: np.ndarray  # float64[8, 3]


def manipulator_max_height_m(rd=None) -> float:
    """Height above the surface that bounds the arm during an overhead grasp (001 sec 4.4.3).

    From the robot description: the arm base sits `mount_in_carriage_m[2]` above the laser,
    which is `grasp_laser_above_surface_m` above the surface while grasping; no part of the arm
    rises more than its full length (base + upper arm + forearm + wrist to grasp point) above
    its base. 0.16 + 0.78 = 0.94 m for EL-E: a table top over a floor click (Fig. 11) is inside.
    """
    from services.common.robot import RobotDescription

    rd = rd or RobotDescription.default()
    a = rd.arm
    return float(a.grasp_laser_above_surface_m + a.mount_in_carriage_m[2]
                 + a.base_height_m + a.upper_arm_m + a.forearm_m + a.wrist_to_tcp_m)


def min_obstacle_returns(beam_step_deg: float = 0.25, row_step_deg: float = 0.3, range_m: float = 0.94,
                         face_m: float = 0.02, incidence_deg: float = 60.0, detect_fraction: float = 0.5) -> int:
    """Returns the smallest obstacle that matters leaves in a tilt scan: the evidence a veto needs.

    One return per beam step (0.25 deg, UTM-30LX) per row (0.3 deg, the tilt encoder) covers
    range^2 * step_beam * step_row of a surface facing the laser, 1/cos(incidence) more when
    inclined. A face of `face_m` x `face_m` (001 sec 4.6.2's 2 cm obstacle) at `incidence_deg`
    at the farthest corner of the swept cuboid (`range_m`: 0.45 m ahead, 0.84 m above the laser
    for EL-E) leaves face^2 cos(inc) / (r^2 step_beam step_row) = 9.9 returns; at least half of them
    (dropouts, dark and specular surfaces) is the threshold: 5. Stray returns are isolated: a mixed pixel
    lands at a uniform depth along its beam between the two surfaces it straddles, one per
    silhouette edge per row at most, and the clipped range noise (3 sigma = 30 mm along the beam,
    UTM-30LX datasheet) of surface returns stays below the cuboid's floor (2 cm above z_top, which
    is itself ~1.8 sigma_z above the surface), so a 26-connected cluster of 5 strays does not
    happen by chance; two cells of two strays each is 4 returns in two clusters: no veto.
    """
    pixel_m2 = range_m ** 2 * math.radians(beam_step_deg) * math.radians(row_step_deg)
    expected = face_m ** 2 * math.cos(math.radians(incidence_deg)) / pixel_m2
    return max(1, int(math.ceil(expected * detect_fraction - 1e-9)))  # count >= half the expected


def sweep_cuboid(grasp_xy: np.ndarray, manipulator_base_xy: np.ndarray, surface_z_m: float,
                 config: GraspConfig = GraspConfig()) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """The swept cuboid: origin, unit length axis, length, z range (001 sec 4.4.3)."""
    g = np.asarray(grasp_xy, dtype=np.float64)[:2]
    b = np.asarray(manipulator_base_xy, dtype=np.float64)[:2]
    v = g - b
    dist = float(np.hypot(*v))
    u = v / dist if dist > 1e-9 else np.array([1.0, 0.0])
    length = dist + config.sweep_extra_length_m
    height = config.sweep_max_height_m if config.sweep_max_height_m is not None else manipulator_max_height_m()
    z0 = surface_z_m + config.sweep_clearance_m
    z1 = surface_z_m + height
    return b, u, length, z0, z1


def in_sweep(points_base: np.ndarray, grasp_xy: np.ndarray, manipulator_base_xy: np.ndarray, surface_z_m: float,
             config: GraspConfig = GraspConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bool[M] inside the swept cuboid, distance along it, offset across it) for each point."""
    b, u, length, z0, z1 = sweep_cuboid(grasp_xy, manipulator_base_xy, surface_z_m, config)
    rel = np.asarray(points_base)[:, :2].astype(np.float64) - b
    along = rel @ u
    across = rel @ np.array([-u[1], u[0]])
    z = np.asarray(points_base)[:, 2]
    inside = (along >= 0) & (along <= length) & (np.abs(across) <= config.sweep_width_m / 2) & (z > z0) & (z <= z1)
    return inside, along, across


def overhead_collision_check(points_base: np.ndarray, grasp_xy: np.ndarray, manipulator_base_xy: np.ndarray,
                             surface_z_m: float, ignore_mask: np.ndarray | None = None,
                             config: GraspConfig = GraspConfig()) -> OverheadResult:
    """Is the volume the arm sweeps during an overhead grasp empty? (001 sec 4.4.3, Fig. 11)

    The cuboid runs from the manipulator base through the grasp point and 10 cm beyond, is
    20 cm wide, and spans from `sweep_clearance_m` above `surface_z_m` (pass z_top, the top of
    the surface's noise band) to the manipulator's max height. Its points go into a 1 cm
    occupancy grid; the volume is blocked by a 26-connected cluster of occupied cells holding
    at least `sweep_min_cluster_points` returns (`min_obstacle_returns`: the evidence the
    smallest obstacle that matters leaves; isolated strays never veto). `colliding_index` lists
    the points of the blocking clusters, `occupied_cells` their cells. `ignore_mask` removes the
    points of the object being grasped.
    """
    import scipy.ndimage as ndi

    pts = check_points(points_base)
    b, u, length, z0, z1 = sweep_cuboid(grasp_xy, manipulator_base_xy, surface_z_m, config)
    inside, along, across = in_sweep(pts, grasp_xy, manipulator_base_xy, surface_z_m, config)
    w = np.array([-u[1], u[0]])
    z = pts[:, 2]
    if ignore_mask is not None:
        inside &= ~np.asarray(ignore_mask, dtype=bool)
    idx = np.nonzero(inside)[0]
    n_cells = 0
    if len(idx):
        cells = np.floor(np.stack([along[idx], across[idx], z[idx]], axis=1) / config.sweep_cell_m).astype(np.int64)
        cells -= cells.min(axis=0)
        grid = np.zeros(tuple(cells.max(axis=0) + 1), dtype=bool)
        grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
        lab, n = ndi.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
        point_lab = lab[cells[:, 0], cells[:, 1], cells[:, 2]]
        per_cluster = np.bincount(point_lab, minlength=n + 1)
        blocking = per_cluster >= config.sweep_min_cluster_points
        blocking[0] = False
        hit = blocking[point_lab]
        n_cells = int(np.isin(lab, np.nonzero(blocking)[0]).sum())
        idx = idx[hit]
    hw = config.sweep_width_m / 2
    corners = []
    for zz in (z0, z1):
        for a, c in ((0.0, -hw), (length, -hw), (length, hw), (0.0, hw)):
            xy = b + a * u + c * w
            corners.append([xy[0], xy[1], zz])
    return OverheadResult(len(idx) == 0, idx, n_cells, np.array(corners))


def footprint_mask(points_base: np.ndarray, feature: GraspFeature, config: GraspConfig = GraspConfig(),
                   dilate_cells: int = 1) -> np.ndarray:
    """bool[M]: points whose (x, y) fall in the object's 1 cm top-down image of all its returns
    (``feature.returns_image``, 001's binary image, whatever the features' image leaves out),
    dilated by a cell.

    The overhead check must not count the object being grasped as an obstacle (001 sec 4.4.3);
    its segmented points are not all of its returns: range noise puts some of them above the
    object, outside the connected component. Whatever lies over the object's footprint is the
    object as far as the descending gripper is concerned.
    """
    import scipy.ndimage as ndi

    img = ndi.binary_dilation(feature.returns_image, iterations=dilate_cells) if dilate_cells else feature.returns_image
    ij = np.floor((np.asarray(points_base, np.float64)[:, :2] - feature.image_origin_xy) / config.image_cell_m).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < img.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < img.shape[1])
    out = np.zeros(len(ij), dtype=bool)
    out[ok] = img[ij[ok, 0], ij[ok, 1]]
    return out


def shadow_mask(points_base: np.ndarray, origins_base: np.ndarray, object_points_base: np.ndarray,
                angle_rad: float, candidates: np.ndarray | None = None) -> np.ndarray:
    """bool[M]: returns in the laser shadow of an object: the beam from its origin to the point passed
    within ``angle_rad`` of one of the object's returns before it ended (at least 1 cm beyond it).

    Nothing else can be seen there, the object occluding it, so such a return is the object's own:
    a mixed pixel of its silhouette, whose range blends the object's and the background's and so lies
    along the beam behind it (the UTM-30LX's main error, Kneip et al. 2009). A real obstacle behind
    the object shows returns outside its shadow (its visible faces), which stay obstacles.
    ``origins_base``: the laser's position for each point (M x 3) or one for all (3,); ``candidates``:
    the indices to test (default all).
    """
    pts = np.asarray(points_base, np.float64)
    out = np.zeros(len(pts), dtype=bool)
    obj = np.asarray(object_points_base, np.float64).reshape(-1, 3)
    idx = np.arange(len(pts)) if candidates is None else np.asarray(candidates, np.int64)
    if len(obj) == 0 or len(idx) == 0:
        return out
    org = np.asarray(origins_base, np.float64)
    org = np.broadcast_to(org, pts.shape) if org.ndim == 1 else org
    for chunk in np.array_split(idx, max(1, len(idx) // 256)):
        o = org[chunk][:, None, :]                        # (n, 1, 3)
        d = pts[chunk][:, None, :] - o                    # beam to the point
        r = np.linalg.norm(d, axis=2)                     # (n, 1)
        u = d / np.maximum(r, 1e-9)[..., None]
        v = obj[None, :, :] - o                           # (n, k, 3) origin to each object return
        along = np.einsum("nkc,nkc->nk", v, np.broadcast_to(u, v.shape))
        off = np.linalg.norm(v - along[..., None] * u, axis=2)
        passed = (along > 0.0) & (along < r - 0.01) & (off <= angle_rad * np.maximum(along, 1e-9))
        out[chunk] = passed.any(axis=1)
    return out


def placement_target(click_xy: np.ndarray, front_edge_xy: np.ndarray,
                     config: GraspConfig = GraspConfig()) -> tuple[np.ndarray, bool]:
    """Move a placement location less than 10 cm behind the front edge to 10 cm (001 sec 4.5).

    Returns (target_xy, moved). "Behind" is measured from the front-edge sample closest to the
    click, along the approach direction (edge -> click), as Medium Navigation defines it.
    """
    c = np.asarray(click_xy, dtype=np.float64)[:2]
    e = np.asarray(front_edge_xy, dtype=np.float64).reshape(-1, 2)
    if len(e) == 0:
        raise PerceptionError("no front-edge samples")
    p = e[np.argmin(np.linalg.norm(e - c, axis=1))]
    v = c - p
    d = float(np.hypot(*v))
    if d >= config.place_behind_edge_m:
        return c, False
    u = v / d if d > 1e-9 else p / max(float(np.hypot(*p)), 1e-9)
    return p + config.place_behind_edge_m * u, True
