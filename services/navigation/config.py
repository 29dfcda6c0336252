"""The navigation service's config: the base-command gate (`gate.py`), the turn-drive-turn
motion primitive (`motion.py`, 001 sec 4.3) and the safety screen (`screen.py`, 001 sec 4.6.2).
Defaults are the papers' values (section cited) or the robot description's limits; a field the
papers give no number for says so and why its default was chosen."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from services.common.robot import RobotDescription


class GateConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    sources: dict[str, int] = Field(
        default_factory=lambda: {"teleop": 100, "navigation": 50, "eval": 10},
        description="named base-command sources and their priorities (higher wins): teleop = a person "
                    "driving, navigation = this service's behaviours, eval = the evaluation harness")
    source_timeout_s: float = Field(0.25, gt=0, description="robot seconds after which a source's last command "
                                                            "counts for nothing (the base's own watchdog, DESIGN sec 5)")
    rate_hz: float = Field(20.0, gt=0, description="how often the gate sends hw/base/cmd_vel (robot time)")
    status_hz: float = Field(2.0, gt=0, description="BaseGateStatus publication rate (and on every change)")
    lease_ttl_s: float = Field(1.0, gt=0, description="the base lease; if the gate dies the driver stops the base "
                                                      "after this at the latest (its cmd_vel watchdog is sooner)")
    lease_retry_s: float = Field(0.5, gt=0, description="robot seconds between attempts to get the base lease")


_BASE = RobotDescription.default().base


class MotionConfig(BaseModel):
    """Turn, move straight ahead, turn (001 sec 4.3)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    speed_mps: float = Field(_BASE.typical_speed_mps, gt=0, le=_BASE.max_speed_mps,
                             description="cruise speed: 002 sec 3, 'typically moves at 0.5 m/s'")
    max_accel_mps2: float = Field(_BASE.max_accel_mps2, gt=0, description="robot description (base)")
    max_yaw_rate_radps: float = Field(1.0, gt=0, le=_BASE.max_yaw_rate_radps,
                                      description="not in the papers: turning in place at 1 rad/s keeps the carriage's "
                                                  "front (0.3 m out) at the cruise speed's 0.3 m/s; below the base's 2 rad/s")
    max_yaw_accel_radps2: float = Field(_BASE.max_yaw_accel_radps2 / 2, gt=0,
                                        description="half the robot description's yaw acceleration (not in the papers)")
    min_yaw_rate_radps: float = Field(0.05, ge=0, description="not in the papers: the smallest turn rate commanded, so a "
                                                               "turn ends against the base's friction")
    heading_gain_per_s: float = Field(2.0, gt=0, description="not in the papers: heading correction while driving "
                                                              "(rad/s per rad of bearing error)")
    position_tolerance_m: float = Field(0.02, gt=0, description="not in the papers: 2 cm, within the 25 cm radial span of "
                                                                 "the grasp workspace (001 Fig. 8) by an order of magnitude")
    heading_tolerance_deg: float = Field(2.0, gt=0, description="not in the papers: 2 deg moves a point 17 cm ahead "
                                                                 "(001 sec 4.3.3) by 6 mm")
    reacquire_deg: float = Field(20.0, gt=0, description="not in the papers: while driving, a bearing error past this "
                                                          "turns in place again (the goal moved aside)")
    decel_fraction: float = Field(0.5, gt=0, le=1, description="not in the papers: the stopping profiles plan at this "
                                                                 "fraction of the acceleration limits, so a base that lags its "
                                                                 "command still stops on the goal")
    latency_s: float = Field(0.1, ge=0, description="not in the papers: command to wheel latency the controller plans "
                                                     "ahead by (the gate's 50 ms period, 50 Hz odometry, the bus)")
    settled_speed_mps: float = Field(0.02, gt=0, description="a phase ends only once the base has slowed below this")
    settled_yaw_rate_radps: float = Field(0.1, gt=0, description="... and turns slower than this")
    rate_hz: float = Field(20.0, gt=0, description="control rate (robot time): the gate's rate")
    stale_grace_s: float = Field(0.5, ge=0, description="a stale input (odometry, or the screen's laser or odometry) "
                                 "stops the base at once; the drive ends `stale_input` only if it stays stale this long "
                                 "(robot time), so a loaded machine's hiccup pauses the drive instead of failing the behaviour")
    odom_max_age_s: float = Field(0.2, gt=0, description="odometry older than this (robot time) stops the base: 10 "
                                                          "periods of the 50 Hz odometry")
    max_goal_distance_m: float = Field(5.0, gt=0, description="a goal farther than this is refused as unreachable: 001 "
                                                               "sec 2 navigates 1.5-2 m; the safety screen's odometry "
                                                               "tracking is only trusted over short distances (001 sec 4.3)")
    max_reverse_m: float = Field(0.50, gt=0, description="not in the papers: the longest backward drive; the laser looks "
                                                          "ahead, so backing up is blind (002 sec 4.5 backs away 40 cm)")
    reverse_speed_mps: float = Field(0.20, gt=0, description="not in the papers: the speed cap backing up (blind)")
    turn_clear_backups: int = Field(1, ge=0, le=3, description=(
        "not in the papers (001's robot stops): a drive the safety screen stopped turning in place, with an obstacle "
        "inside the turning circle and all of it ahead (a table edge, a counter), backs straight up just enough that "
        "the turn clears it (the screen's memory, `screen.reverse_to_turn_m`; blind, within max_reverse_m in all) and "
        "drives on to its goal; this many times per drive; and a goal whose final turn is large (> reacquire_deg) "
        "with an obstacle inside its own turning circle is approached along its heading, the last of it straight; "
        "0 = neither (the papers' stop)"))
    timeout_margin_s: float = Field(10.0, gt=0, description="a drive's own time bound is its profile's duration plus this")


_ROBOT = RobotDescription.default()


class ScreenConfig(BaseModel):
    """The safety screen (001 sec 4.6.2), on whenever a behaviour moves the base."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    carriage_height_m: float = Field(0.90, gt=0, le=_ROBOT.zenither.max_height_m,
                                     description="001 sec 4.6.2: 'a height of approximately 90cm'")
    tilt_deg: float = Field(45.0, gt=0, lt=90, description="not in the papers ('tilts it down'): at 45 deg the line meets "
                                                            "the floor ~1.2 m ahead of the base, beyond the braking distance "
                                                            "at 0.5 m/s (0.125 m at 1 m/s^2), and cuts a 0.75 m table top "
                                                            "0.15 m ahead of the laser")
    half_fov_deg: float = Field(90.0, gt=0, le=135, description="the beams screened: within this of the laser's forward "
                                                                 "axis they look forward and down; the rear of the 270 deg "
                                                                 "line looks up at the robot's own column and arm")
    tilt_speed_radps: float = Field(1.0, gt=0, description="servo speed to the screen's tilt")
    obstacle_height_m: float = Field(0.02, gt=0, description="001 sec 4.6.2: 'obstacles greater than 2cm in height'")
    drop_off_depth_m: float = Field(0.02, gt=0, description="001 sec 4.6.2 'below ground level'; the same 2 cm "
                                                             "(not in the papers)")
    robot_height_m: float = Field(1.70, gt=0, description="002 sec 3: the top of the stereo pair; returns higher are not "
                                                           "in the robot's way")
    range_sigma_m: float = Field(0.010, gt=0, description="UTM-30LX datasheet: repeatability sigma < 10 mm up to 10 m "
                                                           "(the sim's laser: 10 mm on tile and diffuse surfaces)")
    tilt_resolution_deg: float = Field(_ROBOT.laser.tilt_encoder_resolution_deg, gt=0,
                                       description="001 sec 3.2: servo encoders 0.3 deg")
    false_stops_per_hour: float = Field(0.01, gt=0, description="not in the papers: the design target the noise model "
                                                                 "sets the run length with (min_run)")
    side_margin_m: float = Field(0.05, ge=0, description="not in the papers: the corridor is the footprint's width plus "
                                                          "this on each side")
    carriage_plate_above_m: float = Field(0.03, ge=0, description="the robot's forward profile (`screen.front_profile`): "
                                                                   "the carriage plate's underside above the carriage "
                                                                   "height (the sim's model.py geometry)")
    carriage_half_length_m: float = Field(0.07, ge=0, description="... the plate's half length ahead of carriage_x_m "
                                                                   "(model.py): the carriage's front 0.33 m ahead")
    fingertip_beyond_tcp_m: float = Field(0.02, ge=0, description="... the fingertips beyond the folded arm's TCP "
                                                                   "(ArmSpec: the TCP is 2 cm above the fingertips)")
    gripper_half_height_m: float = Field(0.05, ge=0, description="... from the TCP down to the folded gripper's lowest "
                                                                  "point (palm 6 cm tall, model.py) plus 2 cm")
    stop_margin_m: float = Field(0.05, ge=0, description="not in the papers: left between the body's front and an "
                                                          "obstacle after braking")
    slow_band_m: float = Field(0.30, ge=0, description="not in the papers (nav2's slowdown zone): an obstacle this much "
                                                        "beyond the stopping envelope slows the base")
    slow_factor: float = Field(0.5, gt=0, le=1, description="not in the papers: the gate's speed scale in the slow band")
    latency_s: float = Field(0.10, ge=0, description="line to gate to wheels: a 40 Hz line, the gate's 50 ms period, the bus")
    at_rest_speed_mps: float = Field(0.02, ge=0, description="not in the papers: a measured forward speed below this "
                                                             "with no forward command is odometry noise (turning in "
                                                             "place), not forward motion (as motion.settled_speed_mps)")
    turning_yaw_rate_radps: float = Field(0.2, ge=0, description="above this the base is turning: obstacles within its "
                                                                  "turning circle stop it")
    memory_s: float = Field(10.0, gt=0, description="not in the papers: obstacle returns are kept in odom this long "
                                                     "(robot time), so the one line still stops for what it passed")
    line_max_age_s: float = Field(0.15, gt=0, description="a laser line older than this (robot time) = stop: 6 periods "
                                                           "of the 40 Hz line, 3 of the paper's 20 Hz")
    ready_timeout_s: float = Field(10.0, gt=0, description="robot seconds to bring the carriage to 0.9 m and the tilt "
                                                            "down before a drive (the zenither rises at 0.2 m/s)")
    contact_speed_mps: float = Field(0.10, gt=0, description="not in the papers: the speed cap of a drive whose goal "
                                                              "permits contact (the screen off)")
    lease_ttl_s: float = Field(2.0, gt=0, description="the zenither and tilt leases held during a drive")


class BehavioursConfig(BaseModel):
    """The 001 behaviours' distances (001 sec 4.3.1-4.3.3; perception computes the features)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    fine_approach_m: float = Field(0.40, gt=0, description="001 sec 4.3.3: first 'until it is 40cm away from' the click")
    fine_laser_above_surface_m: float = Field(0.20, gt=0, description="001 sec 4.3.3: the laser 20 cm above the surface")
    manipulator_distance_m: float = Field(0.17, gt=0, description="001 sec 4.3.3: the manipulator 17 cm from p_close")
    fine_max_click_above_surface_m: float = Field(0.10, gt=0, description=(
        "not in the papers: Fine's laser height uses Medium's surface height, raised to the click's height less this "
        "(the click lies on the object or the surface): an under-read counter (the issue's -35 and -102 mm) still puts "
        "the laser >= 10 cm above the surface; the grasp scan's own surface height is authoritative after"))
    floor_click_max_height_m: float = Field(0.30, gt=0, description="003 sec III: a click lower than 30 cm above the floor "
                                                                     "is a floor button (Follow_Laserpoint); higher is refused")
    person_distance_m: float = Field(0.35, gt=0, description="002 sec 4.5: 'navigate to 35cm from the user'; measured "
                                                              "horizontally from the robot's nearest part at the face's "
                                                              "height, the folded gripper's fingertips (the paper names no "
                                                              "reference point; the arm then holds the object out)")
    wall_standoff_m: float = Field(0.45, gt=0, description="not in 003 ('at the arm's reach'): the manipulator's mount "
                                                            "this far from the wall, inside the arm's 0.58 m reach "
                                                            "(0.19 + 0.21 + 0.18); the folded fingertips (0.33 m ahead "
                                                            "of the mount) stay 12 cm off the wall, outside the "
                                                            "screen's turning circle")
    wall_refine_scans: int = Field(1, ge=0, le=3, description="not in 003: scans of the wall again from the goal and "
                                                               "corrects (the odometry's heading drifts by degrees over "
                                                               "the approach's turns; measured 1-3 deg with none)")
    wall_refine_turn_only_m: float = Field(0.05, ge=0, description="not in 003: a refinement this close to the goal "
                                                                    "only turns in place (a sideways drive of a few cm "
                                                                    "would turn 90 deg twice next to the wall)")
    wall_min_points: int = Field(20, ge=2, description="not in 003: fewer wall returns near the click than this is no "
                                                        "wall line (perception_failed)")
    wall_max_rms_m: float = Field(0.03, gt=0, description="not in 003: a wall line whose residual is larger than this "
                                                           "(a corner, furniture) is refused")


class Field2008Config(BaseModel):
    """The 2008 robot's behaviours: the two-step potential-field approach (002 sec 4.2) and
    docking to a surface's edge (002 sec 4.2.1, 4.3.1). The paper gives the distances; it gives
    no gains (its ref. [5] for the fields): those say "not in 002"."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    first_step_stop_m: float = Field(1.0, gt=0, description="002 sec 4.2: 'drives toward p_l until it is within 1.0m' "
                                                             "(from the base's centre), then the second click")
    object_stop_m: float = Field(0.15, gt=0, description="002 sec 4.2: the attractive field's 'influence stops at 15cm "
                                                          "away from the object' (from the laser scanner to the "
                                                          "located centroid)")
    edge_stop_m: float = Field(0.12, gt=0, description="002 sec 4.3.1: 'stopping when the surface is within ... 12 cm of "
                                                        "the laser scanner'")
    floor_click_max_height_m: float = Field(0.30, gt=0, description="002 sec 4.2: a point 'less than 0.3 meters in "
                                                                     "height' is a floor object; higher: dock first")
    floor_laser_height_m: float = Field(0.02, ge=0.02, description="002 sec 3: 'The URG scans at a height of 2cm above any "
                                                                   "flat surface on which the carriage is operating' "
                                                                   "(the second step on the floor)")
    clear_above_surface_m: float = Field(0.02, gt=0, description="002 sec 3/4.3.1: after docking 'the laser scanner is "
                                                                  "moved up to clear the surface', to 2 cm above it (h2*)")
    edge_hold_m: float = Field(0.01, ge=0, description="not in 002: on a docked surface the second step ends facing the "
                                                        "object once the forward travel left before the 12 cm edge limit "
                                                        "is below this (it may not move farther forward, 002 sec 4.3.1)")
    attract_gain: float = Field(1.0, gt=0, description="not in 002: the attractive force's magnitude (a unit pull)")
    repulse_gain: float = Field(0.00125, ge=0, description="not in 002: k of k (1/rho - 1/rho_0) / rho^2: an obstacle "
                                                            "10 cm from the body pushes as hard as the goal pulls "
                                                            "(the safety screen, not the field, stops the base)")
    repulse_range_m: float = Field(0.5, gt=0, description="not in 002: rho_0, obstacles farther from the body than this "
                                                           "do not push")
    body_front_m: float = Field(0.33, description="the body's outline for rho: the carriage's front ahead of the base "
                                                  "centre (robot description: carriage 0.26 + plate)")
    body_back_m: float = Field(-0.20, description="... the footprint's back")
    body_half_width_m: float = Field(0.20, gt=0, description="... the footprint's half width")
    min_rho_m: float = Field(0.03, gt=0, description="not in 002: rho is clamped here (a point on the body)")
    goal_clear_radius_m: float = Field(0.25, ge=0, description="not in 002: obstacle points this close to the goal do "
                                                                "not push (the clicked object or its surface is the "
                                                                "goal, not an obstacle)")
    speed_mps: float = Field(0.5, gt=0, description="002 sec 3: the base 'typically moves at 0.5 m/s'")
    min_speed_mps: float = Field(0.03, gt=0, description="not in 002: the slowest forward command (a stall-free creep)")
    slow_down_m: float = Field(0.5, gt=0, description="not in 002: full speed until this far from the stop")
    heading_gain: float = Field(1.5, gt=0, description="not in 002: yaw rate per rad of force-heading error")
    max_yaw_rate_radps: float = Field(1.0, gt=0, description="as motion.max_yaw_rate_radps")
    turn_in_place_rad: float = Field(1.2, gt=0, description="not in 002: a force farther off the heading than this turns "
                                                             "in place first")
    control_dt_s: float = Field(0.05, gt=0, description="the drive's control period (motion.rate_hz 20 Hz)")
    locate_max_jump_m: float = Field(0.30, gt=0, description="not in 002: a located centroid this far from the last "
                                                              "one is another object; the step keeps the old one and "
                                                              "counts a miss")
    locate_max_misses: int = Field(20, ge=1, description="not in 002: lines in a row without the object end the second "
                                                         "step perception_failed")
    dock_speed_mps: float = Field(0.10, gt=0, description="the docking drive's speed: screen.contact_speed_mps (contact "
                                                           "permitted: reduced speed, issue 10 item 5)")
    dock_laser_below_h2_m: float = Field(0.0, ge=0, le=0.03, description=(
        "002 sec 4.3.1: the laser 'set at exactly h2*' (0, the default). A selectable alternative: this much below "
        "h2*. With a beam of finite footprint (the sourced UTM-30LX: 8 mm exit, 0.25 deg divergence: ~6 mm radius at "
        "1 m) the slow sweep's last line that still hits the edge has its centre 1-3 mm above the top; at exactly h2* "
        "the docking line then grazes the top as it closes in and its blended ranges read long (README: measured)"))
    dock_slow_down_m: float = Field(0.15, gt=0, description="not in 002: slower over the last 15 cm before the stop")
    dock_corridor_half_width_m: float = Field(0.20, gt=0, description="the edge is looked for in the robot-wide corridor "
                                                                       "ahead of the laser (the footprint's half width)")
    dock_max_overshoot_m: float = Field(0.15, ge=0, description="not in 002: driving this much farther than the sweep's "
                                                                 "edge range less 12 cm without seeing the edge within "
                                                                 "12 cm ends the dock blocked")
    align_max_rms_m: float = Field(0.03, gt=0, description="not in 002: the h2* edge points must lie on a line within "
                                                            "this to align with it (Fig. 7); else face the click")
    max_click_range_m: float = Field(4.0, gt=0, description="not in 002: farther clicks are refused (odometry-tracked "
                                                             "drives are short; motion.max_goal_distance_m)")


class NavigationConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    gate: GateConfig = GateConfig()
    motion: MotionConfig = MotionConfig()
    screen: ScreenConfig = ScreenConfig()
    behaviours: BehavioursConfig = BehavioursConfig()
    field2008: Field2008Config = Field2008Config()
