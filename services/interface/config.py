"""Configuration of the interface service: laser-pointer clicks, clicks from clients, faces.

One pydantic model per component, gathered in `InterfaceConfig`. Defaults are the papers'
values where the papers give one (the section is named on the field); where they do not, the
value is this project's choice and the field's description says so and why.

Print the resolved defaults with ``python -m services.interface.config``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Cfg(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SpotConfig(_Cfg):
    """Green laser spot detection in the omni image (002 sec 4.1, 001 sec 3.2).

    The real omni camera is monochrome behind a narrow-band green filter (532 nm, 3 nm
    bandwidth), so only laser light survives. On an RGB render the filter is emulated by the
    green excess G - max(R, B), which is ~0 for white, grey and yellow light and large where
    the laser adds green; a single-channel image is taken as already filtered.
    """

    min_green_level: int = Field(
        150, ge=0, le=255,
        description="G level a spot pixel of an RGB image must reach: a laser dot is among the "
        "brightest things in view (a camera saturates on it).")
    min_green_excess: int = Field(
        40, ge=0, le=255,
        description="narrow-band level a spot pixel must reach: G - max(R, B) of an RGB image "
        "(the light only a green laser adds: white, grey and yellow surfaces give ~0), or the "
        "grey level of an already filtered image.")
    min_rise: float = Field(
        30.0, ge=0.0,
        description="how far the narrow-band level must rise above the pixel's running "
        "background: the temporal cue that a spot appeared (a static green object does not rise).")
    background_alpha: float = Field(
        0.05, gt=0.0, le=1.0,
        description="running-average rate of the background model per frame away from spots.")
    foreground_alpha: float = Field(
        0.0, ge=0.0, le=1.0,
        description="background rate on pixels currently seen as a spot: 0 keeps a held spot "
        "from being absorbed into the background while it persists.")
    min_area_px: int = Field(1, ge=1, description="smallest spot blob (pixels).")
    max_area_px: int = Field(
        400, ge=1,
        description="largest spot blob (pixels); a laser dot is small, a green object that "
        "appears (e.g. a passer-by's shirt) is not.")
    persist_frames: int = Field(
        3, ge=1,
        description="consecutive frames the spot must be seen at the same place before it is "
        "a click (a flicker or a noise burst is not).")
    gate_px: float = Field(
        12.0, gt=0.0,
        description="how far (pixels) the spot may move between frames and stay the same track "
        "(a hand-held pointer jitters).")
    max_missed_frames: int = Field(
        2, ge=0, description="frames a confirmed track may go unseen before it is dropped "
        "(a tentative one must be seen on consecutive frames).")
    max_changed_fraction: float = Field(
        0.01, gt=0.0, le=1.0,
        description="if more than this fraction of the image rises at once, the scene changed "
        "(the robot moved, the light changed), not a spot: the background is re-learnt.")

    @model_validator(mode="after")
    def _area_order(self) -> "SpotConfig":
        if self.max_area_px < self.min_area_px:
            raise ValueError("max_area_px must be >= min_area_px")
        return self


class StereoConfig(_Cfg):
    """Pan/tilt stereo estimation of the spot's 3D point (002 sec 4.1)."""

    pixel_sigma_px: float = Field(
        0.5, gt=0.0,
        description="1-sigma pixel localisation error of a spot or face centre, used to turn "
        "the disparity into a depth uncertainty (sigma_z = z^2 sqrt(2) sigma_px / (f b)).")
    max_ray_gap_m: float = Field(
        0.05, gt=0.0,
        description="left/right rays that pass further apart than this are not the same point "
        "(wrong match, or off the epipolar line).")
    max_reprojection_px: float = Field(
        2.0, gt=0.0,
        description="the triangulated point must reproject this close to both pixels.")
    min_depth_m: float = Field(0.2, gt=0.0, description="nearest plausible triangulated point.")
    max_depth_m: float = Field(
        8.0, gt=0.0, description="farthest plausible triangulated point (stereo of a 52 deg "
        "pair with a short baseline is meaningless beyond this).")
    max_prior_distance_m: float = Field(
        0.5, gt=0.0,
        description="a stereo point further than this from the omni ray is not the omni spot.")
    aim_default_range_m: float = Field(
        2.0, gt=0.0,
        description="range assumed along the omni ray when it does not meet the floor, to aim "
        "the stereo pair (the omni camera does not measure depth).")
    aim_max_range_m: float = Field(
        6.0, gt=0.0, description="a floor hit farther than this is aimed at this range instead.")
    aim_tolerance_rad: float = Field(
        1e-5, gt=0.0, description="pan/tilt solver stops when the target is this close to the "
        "optical axis.")
    aim_max_iterations: int = Field(20, ge=1, description="pan/tilt solver iteration cap.")
    dwell_pairs: int = Field(
        5, ge=1,
        description="stereo pairs taken with the head still while the user holds the spot (0.5 s at 10 Hz): "
        "the dwell over which the click is estimated (issue 9; 001 sec 4.1: the user 'briefly illuminates' "
        "the location). 1 = the first pair only (the behaviour before issue 9).")
    dwell_min_found: int = Field(
        3, ge=1, description="pairs of the dwell in which the spot must be found for a click.")
    dwell_estimate: Literal["median", "first"] = Field(
        "median", description="'median': the per-axis median of the dwell's points (robust to the hand's "
        "wobble); 'first': the first pair's point (before issue 9: 25-28 cm off the object when the hand wobbled).")
    temporal_cue: bool = Field(
        True, description="stereo spot candidates must rise above their minimum over the dwell (the omni "
        "stage's temporal cue, in stereo): a static green object never does. Off: single-frame candidates "
        "(before issue 9: locked onto a green bottle top 57.5 cm from the spot).")


class ApproachConfig(_Cfg):
    """The two-step approach for far points (002 sec 4.2 and 4.5, 003 sec IV-A)."""

    second_click_distance_m: float = Field(
        1.0, gt=0.0,
        description="002 sec 4.2: the robot drives toward the point until it is within 1.0 m, "
        "then the user makes a second selection.")


class ClickConfig(_Cfg):
    """Validation of clicks from any client (issue 5 part 2, DESIGN sec 7)."""

    known_frames: tuple[str, ...] = Field(
        ("base",), description="frames a click may be given in; the interface publishes in base.")
    max_range_m: float = Field(
        8.0, gt=0.0,
        description="horizontal distance from base beyond which a click is refused (the stereo "
        "pair's useful range; the papers' clicks were within a room).")
    min_height_m: float = Field(
        -0.1, description="lowest plausible click (floor level, with noise).")
    max_height_m: float = Field(
        2.5, description="highest plausible click (top of the walls EL-E's omni camera sees).")
    min_range_m: float = Field(
        0.15, ge=0.0,
        description="a click closer than this (horizontally) is on the robot itself.")
    occlusion_margin_m: float = Field(
        0.10, ge=0.0,
        description="a range return this much nearer than the click along its line of sight "
        "means the click is behind a surface.")
    pixel_cone_rad: float = Field(
        0.03, gt=0.0,
        description="half-angle of the cone around a clicked pixel's ray in which range "
        "returns are candidates (~1.7 deg): a table top seen from 1-2 m is hit at a grazing angle, "
        "where the scan's rows lie ~10-15 cm apart; a 0.6 deg cone missed them and landed on the "
        "floor behind the table.")
    pixel_method: Literal["nearest", "plane"] = Field(
        "plane", description="'nearest': the nearest return in the cone (the touch-screen rule); 'plane': the ray "
        "intersected with the plane of the first surface's returns in the cone (measured: the nearest return is "
        "~12 cm short of the true point on a table top 1.7 m away, the plane within a few cm)")
    pixel_depth_window_m: float = Field(
        0.2, gt=0.0, description="returns within this range of the nearest one belong to the first surface")


class FaceConfig(_Cfg):
    """Viola-Jones frontal face detection (002 sec 4.5, 003 sec IV-B)."""

    cascade_file: str = Field(
        "haarcascade_frontalface_default.xml",
        description="file under cv2.data.haarcascades; OpenCV's Viola-Jones frontal face cascade.")
    scale_factor: float = Field(1.1, gt=1.0, description="detectMultiScale pyramid step.")
    min_neighbors: int = Field(
        5, ge=0,
        description="detectMultiScale overlapping detections needed for a face; 5 rather than "
        "OpenCV's 3 keeps textured backgrounds from firing (the papers give no value).")
    min_size_px: int = Field(
        24, ge=1, description="smallest face box (the cascade's 24 px window).")
    max_size_px: int = Field(0, ge=0, description="largest face box; 0 = no limit.")
    equalize_histogram: bool = Field(
        False, description="equalise the grey image first, as OpenCV's face samples do; off "
        "by default: on the sim's evenly lit renders it only amplifies background texture.")
    max_size_ratio: float = Field(
        1.3, ge=1.0, description="left/right face boxes must have similar sizes.")
    aim_face_width_m: float = Field(
        0.15, gt=0.0, description="not in the papers: a face found in one stereo image only is "
        "looked at again with the pair turned toward it, at the depth where a face this wide spans "
        "its box (an adult face's width; only aims the head, the stereo measures the face).")
    max_ray_gap_m: float = Field(
        0.10, gt=0.0,
        description="left/right rays through the two box centres must pass this close; box "
        "centres jitter by a few pixels, so looser than the spot's gap.")
    max_reprojection_px: float = Field(
        6.0, gt=0.0,
        description="the face's triangulated centre must reproject this close to both box "
        "centres (the cascade's boxes jitter by a few pixels between the two images).")
    radius_t_f_m: float = Field(
        1.0, gt=0.0,
        description="t_f, radius of the vertical cylinder around the click in which a face makes "
        "it a click on a person (003 sec IV-B). 003 gives no value; 002 sec 4.5 delivers when "
        "the distance between the face and the laser detection is below 1.0 m, used here.")
    min_face_height_m: float = Field(
        0.5, description="a face lower than this is not a seated or standing person's.")
    max_face_height_m: float = Field(2.2, description="a face higher than this is not a person's.")


class InterfaceConfig(_Cfg):
    """Everything the interface service's pure algorithms read."""

    spot: SpotConfig = SpotConfig()
    stereo: StereoConfig = StereoConfig()
    approach: ApproachConfig = ApproachConfig()
    click: ClickConfig = ClickConfig()
    face: FaceConfig = FaceConfig()


class InterfaceServiceConfig(BaseModel):
    """The interface service: its cameras, head timing, and the algorithms' config."""

    model_config = ConfigDict(extra="forbid")
    algorithms: InterfaceConfig = InterfaceConfig()
    omni_cameras: tuple[str, ...] = Field(
        ("omni", "omni_left", "omni_right"), min_length=1, description="the views of the catadioptric omni camera "
        "watched for the laser spot (hw/cam/<name>/image), each with its own spot detector: 002 sec 4.1's camera sees "
        "~240 deg in azimuth with a blind spot in the rear, which the front view (115 deg) and the two side views "
        "cover; ('omni',): the front view only (a spot beside the robot is never seen: a seated user beside it after "
        "the delivery's 180 deg turn)")
    stereo_cameras: tuple[str, str] = Field(("stereo_left", "stereo_right"), description="the pan/tilt pair, left then right")
    listen_at_start: bool = Field(
        False, description="watch for the laser from start-up; off: only after a ClickRequest or ListenCmd, so an "
        "idle interface costs no camera renders")
    head_tolerance_rad: float = Field(
        0.03, gt=0.0, description="pan/tilt error at which the head has arrived (the servo sags ~0.01 rad under gravity; "
        "the images carry the pose they were taken from, so a small error costs nothing)")
    head_settle_timeout_s: float = Field(5.0, gt=0.0, description="robot seconds to wait for the head to settle")
    stereo_timeout_s: float = Field(5.0, gt=0.0, description="robot seconds to wait for a synchronised stereo pair")
    stereo_attempts: int = Field(3, ge=1, description="stereo pairs tried before a laser click is given up")
    pixel_scan_preset: Literal["grasp", "edge"] = Field(
        "grasp", description="perception scan taken for a pixel click (its field along the line centred on the ray): "
        "the grasp scan's 60 deg of tilt (0-60 deg down) sees from a table 1.4 m away to the floor 0.8 m away; "
        "the paper's edge scan has 40 deg (issue 9)")
    pixel_scan_carriage_height_m: float = Field(
        0.925, ge=0.0, le=0.925, description="laser height for that scan: the top of the zenither, above every table "
        "of 001 Table 1, so the ray's surface (floor or table top) is seen from above")
    pixel_scan_timeout_s: float = Field(120.0, gt=0.0, description="robot seconds for that scan (the scan action's goal timeout)")
    face_search_heights_m: tuple[float, ...] = Field(
        (1.15, 1.55), description="heights above the point at which the head looks for a face: a seated, then a "
        "standing person's face")
    state_dir: str = Field("", description="where the pending click request survives a restart, so a restarted "
                           "interface tells its requester it was lost (default: the supervisor's run folder, "
                           "$ELLE_RUN_DIR; neither: this stack's private folder in the temp folder, "
                           "services.common.state_dir)")


if __name__ == "__main__":
    print(InterfaceServiceConfig().model_dump_json(indent=2))
