"""Perception messages: point clouds, the 3D-scan action, and the task-relevant features.

The scan action ``<ns>/perception/action/scan`` takes a `ScanGoal` (one of the papers' presets,
001 sec 3.2) and returns a `ScanResult` (the cloud in ``base`` and its range image); the service
keeps the last scans by ``scan_id``. Each feature is a query ``<ns>/perception/query/<feature>``
taking a `FeatureRequest` (a click, and the scan to use: a cached one or a cloud given inline).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from schemas.codec import Message, NDArray
from schemas.common import Finite, Header, Pose2D, Struct, Vec3
from schemas.hw import LaserScan

Points3 = Annotated[np.ndarray, NDArray("float32", (None, 3), finite=True, max_abs=1.0e4)]
ScanPresetName = Literal["grasp", "edge", "safety", "zenither_sweep"]
Vec2 = tuple[Finite, Finite]


class PointCloud(Message):
    """Points (m) in ``header.frame`` (normally ``base``), float32 N x 3."""

    header: Header = Header(frame="base")
    points_m: Points3
    intensities: Annotated[np.ndarray, NDArray("float32", (None,))] | None = None


class ScanGoal(Message):
    """A 3D scan. ``preset``: grasp (320x200-style, 80 x 60 deg, averaged, 24 s at 20 Hz),
    edge (80 x 40 deg, 8 s), safety (one line, carriage at 0.9 m, tilted down), zenither_sweep
    (laser level, carriage 0.02 -> 0.92 m; 002 sec 4.2.1). ``azimuth_rad`` centres the horizontal
    field of view (0 = straight ahead); the other fields override the preset."""

    preset: ScanPresetName = "grasp"
    azimuth_rad: Finite = Field(0.0, ge=-2.3, le=2.3)
    carriage_height_m: Finite | None = Field(None, ge=0.0, le=1.0)
    tilt_center_deg: Finite | None = Field(None, ge=-60.0, le=90.0)
    hfov_deg: Finite | None = Field(None, gt=0.0, le=270.0)


class ScanFeedback(Message):
    lines: int
    expected_lines: int
    phase: Literal["positioning", "scanning", "assembling"] = "scanning"


class ScanResult(Message):
    """An assembled scan: the cloud in ``base``, its range image (rows = tilt steps or carriage
    heights, cols = beams in the HFOV; NaN = no return), and what each row was taken at."""

    header: Header = Header(frame="base")
    scan_id: str
    preset: ScanPresetName
    duration_s: float
    lines: int
    cloud: PointCloud
    range_image_m: Annotated[np.ndarray, NDArray("float32", (None, None))]
    beam_angles_rad: Annotated[np.ndarray, NDArray("float32", (None,))]
    row_tilt_rad: Annotated[np.ndarray, NDArray("float64", (None,))]
    row_carriage_height_m: Annotated[np.ndarray, NDArray("float64", (None,))]
    odom_start: Pose2D | None = Field(None, description="the base's pose in odom when the scan started (DESIGN sec 4): "
                                                        "a feature in this scan's base frame is tracked in odom with it")
    odom_end: Pose2D | None = Field(None, description="the base's pose in odom when the scan ended")


class FeatureRequest(Message):
    """A feature at a click (``base``) on a scan: ``scan_id`` of a cached scan ("" = the latest),
    or an inline ``cloud``. ``manipulator_xy_m`` defaults to the arm's base from the robot
    description."""

    click_m: Vec3
    scan_id: str = ""
    cloud: PointCloud | None = None
    manipulator_xy_m: Vec2 | None = None


class ObjectInfo(Struct):
    centroid_m: Vec3
    major_axis: Vec3
    length_m: float
    n_points: int
    top_m: float


class SurfaceReply(Message):
    """001 sec 4.2.1: z_top from the z histogram of the VOI (2.5 mm bins, n_max/5 rule)."""

    header: Header = Header(frame="base")
    scan_id: str
    height_m: float
    peak_m: float
    n_max: int
    voi_points: int
    bin_centres_m: Annotated[np.ndarray, NDArray("float64", (None,))]
    counts: Annotated[np.ndarray, NDArray("int64", (None,))]


class ObjectsReply(Message):
    """001 sec 4.2.2: the objects on the surface (1 x 1 x 0.25 cm grid, 26-connected);
    ``target`` indexes the one closest to the click (-1: none)."""

    header: Header = Header(frame="base")
    scan_id: str
    surface_height_m: float
    objects: list[ObjectInfo]
    target: int = -1


class GraspReply(Message):
    """001 sec 4.4.2-4.4.3: the overhead grasp (position, finger yaw, rule) and its
    pre-conditions (flat surface, clear overhead cuboid). ``ok`` only if all hold."""

    header: Header = Header(frame="base")
    scan_id: str
    ok: bool
    reason: str = ""
    surface_height_m: float
    flat: bool
    flat_fraction: float
    overhead_clear: bool | None = None
    rule: Literal["centroid", "raised_point"] | None = None
    grasp_m: Vec3 | None = None
    finger_yaw_rad: float | None = None
    target: ObjectInfo | None = None
    n_objects: int = 0


class PlaceReply(Message):
    """001 sec 4.5: where to place (moved 10 cm behind the front edge when closer)."""

    header: Header = Header(frame="base")
    scan_id: str
    ok: bool
    reason: str = ""
    surface_height_m: float
    target_xy_m: Vec2
    moved: bool
    flat: bool
    overhead_clear: bool


class ApproachReply(Message):
    """001 sec 4.3.2 (Medium Navigation): front edge point, approach direction, goal 40 cm out."""

    header: Header = Header(frame="base")
    scan_id: str
    surface_height_m: float
    edge_point_xy_m: Vec2
    direction_xy: Vec2
    goal_xy_m: Vec2
    goal_heading_rad: float
    pushed: bool


class FineReply(Message):
    """001 sec 4.3.3 (Fine Navigation): the manipulator 17 cm from p_close on the object."""

    header: Header = Header(frame="base")
    scan_id: str
    p_close_xy_m: Vec2
    manipulator_goal_xy_m: Vec2
    heading_rad: float
    used_object: bool


class CoarseReply(Message):
    """001 sec 4.3.1 (Coarse Navigation): free distance toward the click."""

    header: Header = Header(frame="base")
    scan_id: str
    free_distance_m: float
    drive_distance_m: float
    heading_rad: float
    obstacle_m: Vec3 | None = None


class SafetyReply(Message):
    """001 sec 4.6.2: obstacles > 2 cm above the floor, drop-offs, tilting back."""

    header: Header = Header(frame="base")
    scan_id: str
    stop: bool
    obstacle: bool
    closest_obstacle_m: float
    drop_off: bool
    tilt_back: bool


class ClassifyReply(Message):
    """003 sec IV-A: table or wall, from the rectangle of range readings around the click in a
    zenither sweep (the largest difference between adjacent horizontal lines over a threshold)."""

    header: Header = Header(frame="base")
    scan_id: str
    surface: Literal["table", "wall"]
    max_jump_m: float
    jump_row: int


class WallLineReply(Message):
    """003 sec IV-A (Reachout_And_Touch): the least-squares wall line near the click."""

    header: Header = Header(frame="base")
    scan_id: str
    point_xy_m: Vec2
    normal_xy: Vec2
    distance_m: float
    facing_yaw_rad: float
    rms_m: float
    n_points: int


# -- the 2008 robot (002 sec 4.2, 4.2.1) -------------------------------------------------------------
class Sweep2008Goal(Message):
    """The two-pass zenither sweep (002 sec 4.2.1): the laser level, the carriage moved fast over
    ``start_m`` .. ``end_m`` (the paper's 2 cm .. 92 cm) for h1*, then slowly over h1* +- 5 cm for h2*;
    each pass scored by Eq. 1-6 around ``click_m`` (``base``). ``fast_speed_mps`` /
    ``slow_speed_mps`` override the config's (``algorithms.sweep2008``)."""

    click_m: Vec3
    start_m: Finite = Field(0.02, ge=0.0, le=1.0)
    end_m: Finite = Field(0.92, ge=0.0, le=1.0)
    fast_speed_mps: Finite | None = Field(None, gt=0.0, le=0.5)
    slow_speed_mps: Finite | None = Field(None, gt=0.0, le=0.5)


class Sweep2008Feedback(Message):
    sweep: Literal[1, 2] = 1
    phase: Literal["positioning", "sweeping", "scoring"] = "positioning"
    lines: int = 0
    height_m: float = 0.0
    h1_m: float | None = None


class SurfaceHypothesisInfo(Struct):
    """One pass's best hypothesis h* (Eq. 1): its line's height, the beams it spans, its terms."""

    height_m: float
    bearing_start_rad: float
    bearing_end_rad: float
    r_mu_m: float
    F_z: float
    F_theta: float
    f_p: float
    score: float
    n_hypotheses: int
    lines: int


class Sweep2008Result(Message):
    """h1* (fast pass) and h2* (slow pass) heights of the laser (= the carriage height at zero tilt)
    and the h2* edge: its points in ``base`` (the robot stood still), the closest one's range from
    the laser and its bearing, and the base's pose in odom during the sweep (to track the edge)."""

    header: Header = Header(frame="base")
    h1_m: float
    h2_m: float
    first: SurfaceHypothesisInfo
    second: SurfaceHypothesisInfo
    edge_points_m: Points3
    edge_range_m: float
    edge_bearing_rad: float
    duration_s: float
    odom_start: Pose2D | None = None


class Locate2DRequest(Message):
    """The 2D-scan object locator (002 sec 4.2) on one laser ``line`` (as the laser published it:
    it is placed in ``base`` with its own tilt and carriage height), around ``click_m`` (``base``)."""

    click_m: Vec3
    line: LaserScan


class Locate2DReply(Message):
    """The centroid (``base``) of the highest-weight connected component, weights N(p_l, sigma);
    ``found`` False with the reason when no component is of an object's size."""

    header: Header = Header(frame="base")
    found: bool
    reason: str = ""
    centroid_xy_m: Vec2 | None = None
    weight: float = 0.0
    n_points: int = 0
    n_components: int = 0
    range_m: float | None = Field(None, description="the centroid's horizontal distance from the laser")
    bearing_rad: float | None = Field(None, description="... and its bearing from the laser's x axis")


class HandSegmentRequest(Message):
    """The eye-in-hand visual segmentation (002 sec 4.4.2) on the next ``camera`` frame stamped at
    or after ``after_s`` (robot time: the arm at rest over the object), its ellipse projected onto
    the horizontal plane ``plane_height_m`` (``base`` z) through the image's own camera pose."""

    plane_height_m: Finite
    after_s: Finite = 0.0
    camera: Literal["hand"] = "hand"
    aperture_m: Finite | None = Field(..., ge=0.0, le=1.0, description="the gripper's opening while the frame is "
                                      "taken: its fingers are masked out of the view (None, said explicitly: no mask)")


class HandSegmentReply(Message):
    """The segmented object's 2D Gaussian (002 sec 4.4.2, Fig. 8) in pixels and on the plane in
    ``base``: ``center_m`` on the plane, ``major_axis_yaw_rad`` the yaw (``base``, modulo pi) of the
    ellipse's major axis; the gripper spans the minimum cross-section, i.e. closes across it.
    ``found`` False with the reason when no component near the centre is large enough."""

    header: Header = Header(frame="base")
    found: bool
    reason: str = ""
    image_stamp_s: float = 0.0
    camera_height_m: float = Field(0.0, description="the camera above the plane")
    center_px: Vec2 | None = None
    major_axis_angle_px_rad: float = 0.0
    center_m: Vec3 | None = None
    major_axis_yaw_rad: float = 0.0
    sigma_major_m: float = 0.0
    sigma_minor_m: float = 0.0
    area_px: int = 0
