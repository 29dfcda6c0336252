"""Typed configuration of the perception algorithms; the defaults are the papers' values.

Every threshold, resolution and size the perception code uses lives here, with the paper
section it comes from. Where a paper gives no number, the field says so ("not in the paper")
and states why the default was chosen, so nobody mistakes a choice for a requirement.

    python -c "from services.perception.config import PerceptionConfig; print(PerceptionConfig().model_dump_json(indent=2))"
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


# --------------------------------------------------------------------------- scans


class LaserConfig(_Frozen):
    """The Hokuyo UTM-30LX of 001 sec 3.2 (the 2008 robot used a URG at 10 Hz, 002 sec 4.2.1)."""

    angular_resolution_deg: float = Field(0.25, gt=0, description="001 sec 3.2: 0.25 deg")
    line_rate_hz: float = Field(20.0, gt=0, description="001 sec 3.2: planar scans at 20 Hz")
    range_min_m: float = Field(0.1, ge=0, description="UTM-30LX datasheet: 0.1 m")
    range_max_m: float = Field(30.0, gt=0, description="UTM-30LX datasheet: 30 m")
    servo_resolution_deg: float = Field(0.3, gt=0, description="001 sec 3.2: servo encoders 0.3 deg")
    servo_max_speed_deg_s: float = Field(
        300.0, gt=0, description="Dynamixel RX-28 no-load speed (~0.167 s/60 deg); bounds the plan"
    )

    @classmethod
    def from_robot(cls, laser_spec) -> "LaserConfig":
        """The laser as the robot description has it (services.common.robot.LaserSpec)."""
        return cls(
            angular_resolution_deg=laser_spec.resolution_deg,
            line_rate_hz=laser_spec.line_rate_hz,
            range_min_m=laser_spec.range_min_m,
            range_max_m=laser_spec.range_max_m,
            servo_resolution_deg=laser_spec.tilt_encoder_resolution_deg,
            servo_max_speed_deg_s=math.degrees(laser_spec.tilt_max_speed_radps),
        )


class ScanPreset(_Frozen):
    """One of the papers' 3D scans as data (001 sec 3.2, 4.6.2; 002 sec 4.2.1).

    `hfov_deg` is the field of view *along the laser line* (horizontal at zero tilt): 80 deg =
    320 beams of 0.25 deg. `vfov_deg` is the *tilt sweep*: 60 deg = 200 readings of the 0.3 deg
    servo encoder. 001 sec 3.2's text labels them the other way round (80 deg "VFOV", 60 deg
    "HFOV"); its own arithmetic (320 = 80 / 0.25, 200 = 60 / 0.3, 133 = 40 / 0.3) and Fig. 8's
    +-45 deg limit of the laser's field of view say 80 deg lies along the line
    (docs/perception_fidelity.md). The safety screen uses the laser's whole usable field,
    2 x LaserSpec.usable_half_fov_deg = 90 deg (001 Fig. 8; a test checks it).

    `rows` is the paper's row count, which the plan derives from the encoder
    (round(vfov / 0.3 deg)); `lines_per_row` is how many laser lines each row gets: 2.4 makes the
    grasp scan take 24 s at 20 Hz (200 x 2.4 / 20), 1.2 the edge scan 8 s (133 x 1.2 / 20). With
    `average` a row's lines are averaged; without, its first line is kept.
    """

    name: str
    kind: str = Field("tilt", pattern="^(tilt|zenither)$")
    vfov_deg: float = Field(0.0, ge=0, description="tilt sweep (deg); 0 = one held line")
    hfov_deg: float = Field(..., gt=0, le=270, description="along the laser line (deg)")
    rows: int = Field(..., gt=0)
    cols_paper: int = Field(0, ge=0)
    lines_per_row: float = Field(1.0, ge=1.0)
    average: bool = False
    tilt_center_deg: float = Field(0.0, description="middle of the tilt sweep; + = laser pitched down")
    carriage_height_m: float | None = Field(None, description="fixed carriage height, if the preset sets one")
    carriage_start_m: float = 0.0
    carriage_end_m: float = 0.0
    duration_paper_s: float | None = None

    def line_fov_rad(self) -> float:
        """The field of view along the line (rad)."""
        return math.radians(self.hfov_deg)


GRASP_SCAN = ScanPreset(
    name="grasp",
    vfov_deg=60.0,
    hfov_deg=80.0,
    rows=200,
    cols_paper=320,
    lines_per_row=2.4,
    average=True,
    tilt_center_deg=30.0,
    duration_paper_s=24.0,
)
"""001 sec 3.2: 320x200 points (80 deg along the line x 60 deg of tilt), averaged lines, 24 s.
The tilt centre (30 deg down, so 0..60 deg) is not in the paper: the laser sits 20 cm above the
surface (001 sec 4.1.1) and the object is 0.2-0.5 m ahead, 22-45 deg below the horizon."""

EDGE_SCAN = ScanPreset(
    name="edge",
    vfov_deg=40.0,
    hfov_deg=80.0,
    rows=133,
    cols_paper=320,
    lines_per_row=1.2,
    average=False,
    tilt_center_deg=20.0,
    duration_paper_s=8.0,
)
"""001 sec 3.2: 320x133 points (80 deg along the line x 40 deg of tilt), no averaging, 8 s
(Medium Navigation). The tilt centre (20 deg down, so 0..40 deg) is not in the paper: from
Coarse Navigation's stop, 0.5 m short of the surface (001 sec 4.3.1), with the laser 20 cm above
it, the front edge is 22 deg down and the surface behind it (Medium Navigation's 0.7 m VOI)
10-22 deg; the scan keeps the horizon so that farther surfaces are in it too."""

SAFETY_SCAN = ScanPreset(
    name="safety",
    vfov_deg=0.0,
    hfov_deg=90.0,
    rows=1,
    lines_per_row=1.0,
    average=False,
    tilt_center_deg=20.0,
    carriage_height_m=0.9,
    duration_paper_s=None,
)
"""001 sec 4.6.2: carriage at ~0.9 m, laser tilted down, one line per cycle, over the laser's
usable field (+-45 deg past the carriage, 001 Fig. 8). The 20 deg tilt is not in the paper: the
plane then cuts table-top heights close to the body (0.735 m at 0.45 m ahead of the laser,
0.86 m at 0.1 m) and meets the floor ~2.5 m ahead."""

ZENITHER_SWEEP_2008 = ScanPreset(
    name="zenither_sweep",
    kind="zenither",
    vfov_deg=0.0,
    hfov_deg=240.0,
    rows=655,
    lines_per_row=1.0,
    average=False,
    tilt_center_deg=0.0,
    carriage_start_m=0.02,
    carriage_end_m=0.92,
)
"""002 sec 4.2.1: laser level, zenither moved from 2 cm to 92 cm (655 height samples with the
2008 URG, Eq. 2); one line per laser cycle over the URG's 240 deg (the 2008 robot's laser hung
below the carriage, 002 sec 3, so the 2009 carriage's +-45 deg limit does not apply)."""

SCAN_PRESETS: dict[str, ScanPreset] = {
    p.name: p for p in (GRASP_SCAN, EDGE_SCAN, SAFETY_SCAN, ZENITHER_SWEEP_2008)
}


# --------------------------------------------------------------------------- 2009 pipeline


class VoiConfig(_Frozen):
    """Volume of interest around the user-selected location (001 sec 4.2).

    001 sec 4.4.3 equates 1/4 of the VOI cross-section with 400 cm^2, so the cross-section is
    1600 cm^2: 40 x 40 cm. The height is not in the paper; +-20 cm keeps the surface in the VOI
    for a click on an object up to 20 cm tall (the laser is 20 cm above the surface, 4.1.1).
    """

    half_x_m: float = Field(0.20, gt=0)
    half_y_m: float = Field(0.20, gt=0)
    half_z_m: float = Field(0.20, gt=0)


class SurfaceConfig(_Frozen):
    """001 sec 4.2.1: z histogram with 2.5 mm bins; surface top = first bin above bin_max < n_max/5.

    `estimator` picks the *reported* surface height: "paper" is z_top itself (the first bin above
    the peak with fewer than n_max/5 points: by construction ~1.8 sigma_z + half a bin above the
    surface, see docs/perception_fidelity.md); "band_mean" (not in the paper) is the mean of the
    points inside the band the same n_max/5 rule bounds, re-centred on itself, which is unbiased
    for symmetric range noise. Either way z_top stays the cut between "on" and "above" that
    segmentation, Medium Navigation's band and the overhead check use (001 sec 4.2.1-4.4.3).
    """

    bin_m: float = Field(0.0025, gt=0)
    drop_fraction: float = Field(0.2, gt=0, lt=1, description="n_max/5")
    min_points: int = Field(50, ge=1, description="not in the paper: refuse a histogram of noise")
    estimator: Literal["paper", "band_mean"] = Field(
        "paper", description="reported height: 001's z_top, or the mean of the n_max/5 band (not in the paper)")
    band_mean_iterations: int = Field(3, ge=1, description="re-centring passes of band_mean")


class SegmentationConfig(_Frozen):
    """001 sec 4.2.2: 1 x 1 x 0.25 cm occupancy grid, 26-connectivity, 1 cm < length < 50 cm."""

    cell_xy_m: float = Field(0.01, gt=0)
    cell_z_m: float = Field(0.0025, gt=0)
    min_length_m: float = Field(0.01, ge=0)
    max_length_m: float = Field(0.50, gt=0)
    noise_filter: Literal["none", "column_fraction"] = Field(
        "column_fraction", description="not in the paper. 'none' (001 literal): every component 1-50 cm long above the "
        "surface's top bin is an object. With the UTM-30LX's 10 mm range noise the surface's own returns above that bin "
        "(the Gaussian tail past the n_max/5 crossing, ~4% of them) join into 1-5 cm components 4-9 mm up on a bare "
        "floor, so every floor click had an 'object' within t. 'column_fraction': only the returns of 1 cm (x, y) "
        "columns of which at least min_above_fraction are above the surface go into the grid (an object hides the "
        "surface under it; the noise tail is a few % of a column)")
    min_above_fraction: float = Field(0.5, gt=0, le=1, description="not in the paper: see noise_filter (the noise "
                                                                    "tail's expected fraction is ~0.04)")


class CoarseNavConfig(_Frozen):
    """001 sec 4.3.1: VOI of the robot's width and height up to the click; stop 0.5 m short.

    The width and height default to the robot description's (services.common.robot:
    BaseSpec.footprint_width_m, HeadSpec.top_height_m); set them only for another body.
    """

    robot_width_m: float | None = Field(None, gt=0, description="None = BaseSpec.footprint_width_m (0.40 m)")
    robot_height_m: float | None = Field(None, gt=0, description="None = HeadSpec.top_height_m (002 sec 3: 1.70 m)")
    ground_clearance_m: float = Field(0.02, ge=0, description="ground plane removal; 001 4.6.2's 2 cm")
    stop_distance_m: float = Field(0.50, ge=0)
    obstacle_cell_m: float = Field(0.05, gt=0, description="not in the paper: corridor grid")
    obstacle_min_points: int = Field(5, ge=1, description="not in the paper: returns per obstacle cell")


class CorridorNoiseConfig(_Frozen):
    """Coarse Navigation's obstacle test against the floor's noise (issue 10; corridor.py). The
    paper gives no test ("estimates how far forward it can go without colliding with an
    obstacle", 001 sec 4.3.1); ``fixed_count`` is this project's earlier rule (a cell with
    ``CoarseNavConfig.obstacle_min_points`` returns above the clearance)."""

    test: str = Field("noise_model", pattern="^(noise_model|fixed_count)$")
    range_sigma_m: float = Field(0.010, gt=0, description="UTM-30LX datasheet: sigma < 10 mm up to 10 m; the floor's "
                                                           "noise measured on the scan is used when larger")
    false_obstacle_prob: float = Field(0.01, gt=0, lt=1, description="not in the paper: probability that floor noise makes "
                                                                      "an obstacle anywhere in the corridor, per scan")
    min_returns: int = Field(2, ge=1, description="a lone return is never an obstacle")
    exclude_click: bool = Field(True, description="the clicked object (within the VOI, not below the click) does not "
                                                  "stop the approach to it")


class MediumNavConfig(_Frozen):
    """001 sec 4.3.2: surface band [z_top-0.02, z_top], 1 deg bins, 5 cm push, goal 40 cm."""

    band_m: float = Field(0.02, gt=0)
    grid_m: float = Field(
        0.01, gt=0, description="not in the paper: 1 cm, the resolution of its other grids"
    )
    angular_bin_deg: float = Field(1.0, gt=0)
    push_threshold_m: float = Field(0.05, gt=0)
    push_step_m: float = Field(0.005, gt=0, description="not in the paper: potential-field step")
    push_max_iterations: int = Field(100, gt=0)
    goal_distance_m: float = Field(0.40, gt=0)
    voi: VoiConfig = VoiConfig(half_x_m=0.35, half_y_m=0.35, half_z_m=0.20)


class FineNavConfig(_Frozen):
    """001 sec 4.3.3: the manipulator 17 cm from p_close, oriented towards it."""

    manipulator_distance_m: float = Field(0.17, gt=0)


class GraspConfig(_Frozen):
    """001 sec 4.4.2-4.4.3 and 4.5."""

    image_cell_m: float = Field(0.01, gt=0, description="4.4.2: 1 cm top-down binary image")
    image_min_cell_fraction: float = Field(
        0.25, ge=0, lt=1, description="not in the paper at > 0: a cell of the 1 cm image is occupied when it holds at least "
        "this fraction of the median occupied cell's returns (a cell the object covers by about a quarter at the local "
        "density); 0: the paper's binary image, any return. The laser's range noise spills a few returns of an object's "
        "top into the cells beyond its edges and the binary image keeps every one: a 10 cm hand towel measured 12.5-14.2 "
        "cm across, so 001's rule took the raised-point grasp at its corner (`elle bench grasp-point`, 25 objects x "
        "table/floor x 2 seeds: the grasp point's median distance from the centre 0.79 cm with 0, 0.35 cm with 0.25; "
        "over 2 cm in 15 and 9 of 55; the towel and the slipper 7 of 8 raised-point corners with 0, none with 0.25; "
        "the bowl, book and plate raised either way)")
    gripper_opening_m: float = Field(0.12, gt=0, description="4.4.2: 12 cm between the fingers")
    raised_band_m: float = Field(0.005, gt=0, description="4.4.2: points < 5 mm below the max height")
    flat_band_m: float = Field(0.10, gt=0, description="4.4.3: [z_top-0.1, z_top+0.1]")
    flat_grid_m: float = Field(
        0.02, gt=0, description="not in the paper: 2 cm cells fill at the grasp scan's density"
    )
    flat_fraction: float = Field(0.25, gt=0, lt=1, description="4.4.3: occupied > 1/4")
    sweep_width_m: float = Field(0.20, gt=0, description="4.4.3: width of the open gripper")
    sweep_extra_length_m: float = Field(0.10, ge=0, description="4.4.3: + half the gripper width")
    sweep_max_height_m: float | None = Field(
        None, gt=0, description="cuboid height above the surface; None = the robot description's bound "
        "(grasp.manipulator_max_height_m: arm base above the surface + the arm's full length)")
    sweep_clearance_m: float = Field(
        0.02, ge=0, description="not in the paper: the cuboid starts this far above z_top (4.6.2's 2 cm)")
    sweep_cell_m: float = Field(0.01, gt=0, description="occupancy grid of the swept volume")
    sweep_min_cluster_points: int = Field(
        5, ge=1, description="not in the paper: an obstacle is a 26-connected cluster of occupied cells "
        "holding at least this many returns; = grasp.min_obstacle_returns() (half the returns a 2 x 2 cm "
        "face at 60 deg incidence gives at the cuboid's far corner), so isolated stray returns never veto")
    place_behind_edge_m: float = Field(0.10, gt=0, description="4.5: 10 cm behind the edge")
    overhead_ignore_shadow: bool = Field(
        True, description="not in the paper: the overhead check also ignores the returns in the target's laser shadow "
        "(on a beam that passed the object before it ended: nothing else is visible there, so they are the mixed pixels "
        "of its silhouette, whose blended ranges lie behind it at heights up to its top); False: only its segmented "
        "points and its footprint (the check before: 10 of 12 tall objects on a sim table vetoed by their own veil)")
    veil_filter: Literal["none", "shadows"] = Field(
        "shadows", description="not in the paper: 'shadows' leaves the veil points of the scan (mixed pixels along the beam "
        "behind an edge, `services.perception.veil`) out of the target's points before the grasp feature (4.4.2); "
        "'none': the paper's, every segmented return (`elle bench grasp-point`, 25 objects on a table and on the floor, 2 "
        "seeds: the grasp point's median distance from the object's true centre 2.1 cm with 'none', 0.8 cm with "
        "'shadows', 0.4 cm from the ray truth's own returns; over 2 cm in 29, 15, 6 of 55 trials). The overhead check "
        "still takes all the target's returns, the veil too, as the object's own")
    veil_min_angle_deg: float = Field(
        10.0, gt=0, lt=90, description="a pair of returns whose connecting line is within this of the beam is a veil "
        "(ROS laser_filters ScanShadowsFilter's default min_angle)")
    veil_neighbour_px: int = Field(
        3, ge=1, description="range-image pixels between the two returns of a pair: 3 (~8 mm at 0.5 m) is past the "
        "averaged rows' range noise (~5 mm); adjacent pixels (~3 mm) made a third of an object's returns veils")
    shadow_angle_rad: float = Field(
        0.0105, gt=0, description="a beam passes the object when it comes this close in angle to one of its returns: "
        "two of the scan's coarser steps (the 0.3 deg servo encoder), which covers the grazing beam's footprint "
        "(the UTM-30LX's ~0.25 deg divergence) and the neighbouring return's offset")


class SafetyConfig(_Frozen):
    """001 sec 4.6.2: obstacles > 2 cm above the floor; points below it; tilting back."""

    obstacle_height_m: float = Field(0.02, gt=0)
    drop_off_depth_m: float = Field(0.02, gt=0, description="not in the paper: symmetric to 2 cm")
    min_points: int = Field(3, ge=1, description="not in the paper: returns per cell, rejects single noisy ones")
    cell_m: float = Field(0.05, gt=0, description="not in the paper: grid for the min_points rule")
    self_radius_m: float = Field(0.20, ge=0, description="not in the paper: returns this close to the laser are the robot")
    floor_band_m: float = Field(0.50, gt=0, description="points used to fit the floor's pitch")
    tilt_back_threshold_deg: float = Field(
        3.0, gt=0, description="not in the paper; 002 sec 3: tips over at ~10 deg"
    )
    tilt_fit_rms_m: float = Field(
        0.03, gt=0, description="not in the paper: a tilt moves the whole floor line; a step does not fit"
    )
    max_range_m: float = Field(5.0, gt=0, description="points farther than this are ignored")


# --------------------------------------------------------------------------- 003 classifiers


class ClassifierConfig(_Frozen):
    """003 sec IV: table vs wall, wall line, objects near a floor click."""

    floor_click_height_m: float = Field(0.30, gt=0, description="003 IV-A: 30 cm")
    table_jump_m: float = Field(
        0.10, gt=0, description="not in the paper: adjacent-line range jump that marks a table"
    )
    patch_half_width_m: float = Field(0.15, gt=0, description="not in the paper: square patch")
    patch_half_height_m: float = Field(0.15, gt=0)
    no_return_rows: int = Field(3, ge=0, description=(
        "not in the paper: a return followed, in the next lines up, by this many lines with no return counts as a "
        "jump into free space (003 IV-A: 'a sudden change in the amount of free space perceived'); a lone "
        "dropout stays missing data. 0 = ignore no-returns (the earlier reading)"))
    max_range_m: float = Field(30.0, gt=0, description="UTM-30LX maximum range: the free space a no-return stands for")
    object_radius_m: float = Field(0.20, gt=0, description="003 IV-D: t, set by the designer")
    component_gap_m: float = Field(0.03, gt=0, description="002 sec 4.2.1: consecutive within 3 cm")
    min_object_size_m: float = Field(0.01, ge=0, description="not in the paper")
    max_object_size_m: float = Field(0.40, gt=0, description="not in the paper")


# --------------------------------------------------------------------------- 2008 pipeline


class Sweep2008Config(_Frozen):
    """002 sec 4.2-4.3: zenither sweep hypotheses, Eq. 1-6, and the 2D-scan object locator."""

    component_gap_m: float = Field(0.03, gt=0, description="002 4.2.1: within 3 cm")
    fz_clip_m: float = Field(0.5, gt=0, description="Eq. 2 upper bound 0.5 m")
    click_sigma_m: float = Field(0.20, gt=0, description="Eq. 6: Sigma = 20 I cm (read as sigma)")
    refine_half_window_m: float = Field(0.05, gt=0, description="second pass over h1* +- 5 cm")
    min_component_points: int = Field(3, ge=1, description="not in the paper")
    object_min_size_m: float = Field(0.02, ge=0, description="not in the paper: 'too small'")
    object_max_size_m: float = Field(0.40, gt=0, description="not in the paper: 'too large'")
    object_sigma_m: float = Field(0.20, gt=0, description="N(p_l, sigma); sigma not in the paper")
    fast_speed_m_s: float = Field(0.20, gt=0, description="002 sec 3: zenither 0.2 m/s ascent")
    slow_speed_m_s: float = Field(0.02, gt=0, description="not in the paper: 10x slower")
    line_rate_hz: float = Field(10.0, gt=0, description="002 4.2.1: the URG updates at 10 Hz")
    edge_stop_m: float = Field(0.12, gt=0, description="002 4.3.1: stop 12 cm from the surface")
    urg_max_range_m: float = Field(5.6, gt=0, description="the 2008 robot's Hokuyo URG (002 sec 3): returns beyond its "
                                                          "5.6 m are no returns in Eq. 1-6 and the locator; a click "
                                                          "farther is refused")


class VisualSegConfig(_Frozen):
    """002 sec 4.4.2: EM with two Gaussians on 6-D pixel features (after Blobworld)."""

    work_width_px: int = Field(80, ge=16, description="not in the paper: EM on a downsampled image")
    texture_sigma_px: float = Field(1.5, gt=0, description="Blobworld-style second-moment scale")
    object_weight: float = Field(0.1, gt=0, lt=0.5, description="small mixture weight (object)")
    object_variance_scale: float = Field(0.25, gt=0, description="low variance (object), a fraction of the data covariance")
    background_variance_scale: float = Field(1.0, gt=0, description="high variance (background)")
    centre_window_fraction: float = Field(
        0.1, gt=0, le=1, description="not in the paper: window whose mean colour/texture seeds both Gaussians"
    )
    em_iterations: int = Field(30, ge=1)
    em_tolerance: float = Field(1e-4, gt=0)
    morph_kernel_px: int = Field(5, ge=1, description="open/close kernel, full-resolution pixels")
    min_area_fraction: float = Field(0.002, ge=0, description="component size threshold")
    roi_half_m: float = Field(0.15, gt=0, description="not in the paper: the hand_segment query segments the central "
                              "+-15 cm (on the plane) of the view; the 150 deg lens (002 sec 3) at 30 cm sees +-0.7 m of "
                              "the floor, the robot's own base and carriage included, and objects are < 20 cm (001 sec "
                              "4.4.1)")
    gripper_margin_px: int = Field(3, ge=0, description="not in the paper: the robot's own gripper, masked out of the "
                                   "hand camera's view, grown by this many pixels")


class PerceptionConfig(_Frozen):
    """All of perception's algorithm settings; the service builds its own from a stack file."""

    laser: LaserConfig = LaserConfig()
    voi: VoiConfig = VoiConfig()
    surface: SurfaceConfig = SurfaceConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    coarse: CoarseNavConfig = CoarseNavConfig()
    corridor: CorridorNoiseConfig = CorridorNoiseConfig()
    medium: MediumNavConfig = MediumNavConfig()
    fine: FineNavConfig = FineNavConfig()
    grasp: GraspConfig = GraspConfig()
    safety: SafetyConfig = SafetyConfig()
    classifier: ClassifierConfig = ClassifierConfig()
    sweep2008: Sweep2008Config = Sweep2008Config()
    visual: VisualSegConfig = VisualSegConfig()



class PerceptionServiceConfig(BaseModel):
    """The perception service: its scan handling, and the algorithms' config."""

    model_config = ConfigDict(extra="forbid")
    algorithms: PerceptionConfig = PerceptionConfig()
    cached_scans: int = Field(4, ge=1, description="scans kept for feature queries by scan_id")
    max_queries_in_flight: int = Field(2, ge=1, description="feature queries handled at once per feature; beyond, refused "
                                       "with a reason (admission control: 48 MB clouds at 4/s grew perception to 1.9 GB)")
    max_request_mb: float = Field(16.0, gt=0, description="largest feature request (an inline cloud: 16 MB = 1.4 M points); "
                                  "beyond, refused with a reason before it is decoded")
    max_lines: int = Field(4096, gt=0, description="laser lines buffered during one scan")
    positioning_tilt_speed_radps: float = Field(2.0, gt=0, description="tilt speed while moving to a scan's start")
    positioning_timeout_s: float = Field(30.0, gt=0, description="robot seconds for carriage and tilt to reach the start")
    height_tolerance_m: float = Field(0.003, gt=0, description="carriage error at which it has arrived")
    line_timeout_s: float = Field(5.0, gt=0, description="robot seconds without a laser line before a scan fails")
    hand_image_timeout_s: float = Field(2.0, gt=0, description="robot seconds to wait for a hand camera frame (10 Hz) "
                                        "for a hand_segment query before answering 'no frame'")
    state_max_age_s: float = Field(0.5, gt=0, description="fail closed: carriage/tilt/odometry states older than this "
                                                          "(robot time) stop a scan (the sim publishes them at 50 Hz)")
    lease_ttl_s: float = Field(2.0, gt=0, description="lease on the carriage and the tilt servo during a scan, renewed every ttl/4")
    wall_radius_m: float = Field(0.5, gt=0, description="not in 003: returns this close (horizontally) to the click fit the wall line")
    wall_half_height_m: float = Field(0.3, gt=0, description="not in 003: ... and this close in height")
