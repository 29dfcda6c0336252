"""The manipulation service's config: the overhead-grasp workspace (`kinematics.py`, 001 Fig. 8),
the overhead grasp (`grasp.py`, 001 sec 4.4.1), placing (001 sec 4.5), delivering (003 sec IV-B,
002 sec 4.5), reaching out to touch (003 sec IV-A), the collision monitor (`monitor.py`, 001 sec
4.6.3) and the gripper state (`gripper_state.py`). Defaults are the papers' values (section
cited) or the robot description's limits; a field the papers give no number for says so and why
its default was chosen."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.common.robot import RobotDescription

_RD = RobotDescription.default()
_ARM, _GRIP = _RD.arm, _RD.gripper


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class WorkspaceConfig(_Frozen):
    """Where an overhead grasp or placement may be commanded (001 Fig. 8)."""

    radius_min_m: float = Field(_ARM.workspace_radius_min_m, gt=0, description="001 Fig. 8: 10 cm from the manipulator")
    radius_max_m: float = Field(_ARM.workspace_radius_max_m, gt=0, description="001 Fig. 8: 35 cm from the manipulator")
    half_angle_deg: float = Field(_ARM.workspace_half_angle_deg, gt=0, le=90,
                                  description="001 Fig. 8: -45..45 deg (the carriage limits the laser's view)")
    laser_above_surface_m: float = Field(_ARM.grasp_laser_above_surface_m, gt=0,
                                         description="the carriage (laser) this far above the surface while grasping or "
                                                     "placing: the robot description's canonical grasp height, at which the "
                                                     "whole 20 cm descent is reachable over the workspace")
    max_object_height_m: float = Field(0.20, gt=0, description="001 sec 4.4.1: objects are assumed lower than 20 cm")


class GraspConfig(_Frozen):
    """The overhead grasp with force-sensing fingers (001 sec 4.4.1)."""

    start_above_surface_m: float = Field(_ARM.grasp_start_above_surface_m, gt=0,
                                         description="001 sec 4.4.1: the gripper starts 20 cm above the surface (fingertips)")
    descend_speed_mps: float = Field(0.05, gt=0, description="not in the papers: 5 cm/s; the 100 Hz sensors then stop "
                                                              "the descent within ~1 mm of a contact")
    accel_mps2: float = Field(0.25, gt=0, description="not in the papers: the descent and the lift start with this "
                                                       "acceleration (5 cm/s in 0.2 s)")
    descend_below_surface_m: float = Field(0.01, ge=0, description="not in the papers: 'descended too far' = fingertips "
                                                                    "1 cm below the surface estimate (its error is a few mm)")
    palm_ir_follow_m: float = Field(0.03, ge=0, description="not in the papers: the sim's palm IR (its beam as long as the "
                                    "fingers) breaks when the fingertips reach the object's top, not when the object is "
                                    "between the fingers (001 sec 4.4.1); the descent goes on this far after the break (a "
                                    "finger or plate contact or the lowest point first). 0 = stop at the break (literal: "
                                    "closes above flat objects in this sim, see the README)")
    finger_contact_n: float = Field(1.0, gt=0, description="001 sec 4.4.1: a finger force > 1.0 N in the vertical "
                                                            "direction (finger x) is a contact with the surface")
    forceplate_contact_n: float = Field(4.0, gt=0, description="the force plate 'detects a contact' (001 sec 4.4.1 gives "
                                                                "no number): its vertical deviation from the collision-free "
                                                                "table above the collision threshold of 001 sec 4.6.3, 4 N")
    finger_on_top: Literal["close", "recentre"] = Field(
        "recentre", description="what a descent ended by ONE finger's vertical contact with nothing between the fingers "
        "(the palm IR dark) does. 'close' (literal 001 sec 4.4.1): close where it stopped; a finger standing on a cup's "
        "rim then pinches the rim's top edge and lifts nothing. 'recentre' (not in the papers): the object's edge is under "
        "that finger, so the gripper rises `recentre_rise_m`, moves `recentre_shift_m` toward that finger along the "
        "closing axis and descends again (at most `max_recentres` times; both fingers on top close as 001; a shifted "
        "point the arm cannot reach fails the grasp with that reason)")
    recentre_with_palm_ir: bool = Field(False, description="not in the papers: recentre (finger_on_top) also when the palm "
                                        "IR saw the object before ONE finger's vertical contact ended the descent: a flat "
                                        "object nearly as wide as the aperture (the 10 cm hand towel in the 12 cm gripper) "
                                        "with one finger on its edge, which the close then pinches (Table 3 trial 43; the "
                                        "bench's towels across the reach); only for a contact with the fingertips more "
                                        "than recentre_min_above_surface_m above the surface estimate (lower, the finger "
                                        "met the surface beside the object)")
    recentre_min_above_surface_m: float = Field(0.01, ge=0, description="not in the papers: see recentre_with_palm_ir "
                                                "(the surface estimate's error is a few mm, the towel 3 cm tall)")
    recentre_shift_m: float = Field(_GRIP.pad_thickness_m + 0.004 + 0.010, gt=0, description="not in the papers: the "
                                    "sideways move of a recentre: the finger's own width across the closing axis (its "
                                    "6 mm pad and 4 mm strip, robot description: the edge it met is under it) and 1 cm, "
                                    "the overhead grasp point's median error (`elle bench grasp-point`: 0.8 cm)")
    recentre_rise_m: float = Field(0.01, gt=0, description="not in the papers: up this far above the finger's contact "
                                                            "before the sideways move, so the finger clears the edge")
    max_recentres: int = Field(1, ge=0, description="not in the papers: recentre at most this often per grasp")
    relieve_press: bool = Field(True, description="not in the papers: after a descent ended by a finger's or the force "
                                "plate's contact, raise the fingertips until they no longer press before the close "
                                "(`relieve_below_n`, at most `relieve_max_m`). The descent's overshoot at 5 cm/s leaves "
                                "15-35 N on a fingertip on the stiff floor; that finger's floor friction then holds it and "
                                "ends the close with a squeeze above 8 N before the fingers move, and its press tilts the "
                                "hand ~1 mm across the fingers, so the other finger passes over a flat thing (the dollar "
                                "bill, session 21). False: close where the descent stopped (literal 001 sec 4.4.1)")
    relieve_below_n: float = Field(0.5, gt=0, description="not in the papers: relieved = both fingers' vertical force "
                                   "(tared) below this, half the 1 N contact (001 sec 4.4.1), and the force plate's below "
                                   "half its contact")
    relieve_speed_mps: float = Field(0.005, gt=0, description="not in the papers: the relief's upward speed (5 mm/s: one "
                                     "50 Hz tick = 0.1 mm, so it stops within a few tenths of a mm of the surface)")
    relieve_max_m: float = Field(0.004, gt=0, description="not in the papers: the relief rises at most this far, then "
                                 "closes where it is (a contact that does not ease is the object, not the surface)")
    close_effort_n: float = Field(10.0, gt=0, le=_GRIP.max_effort_n,
                                  description="not in the papers: the finger effort cap while closing, above the 8 N stop")
    stop_force_n: float = Field(_GRIP.grasp_stop_force_n, gt=0, description="001 sec 4.4.1: close until a finger > 8 N")
    close_stop_force: Literal["squeeze", "magnitude"] = Field(
        "squeeze", description="which finger force the close's 8 N stop reads. 'magnitude' (literal 001 sec 4.4.1: 'either "
        "of the two fingers senses a force > 8N'): the whole tared force, so the axial force of the fingertips still "
        "pressing down after the descent's contact (its overshoot: 9-12 N seen under load) ends the close before the "
        "fingers have moved and the grasp lifts nothing; 'squeeze' (not in the papers): the force across the fingers "
        "(finger y, z), what closing on the object (or the surface) produces, the axial x being the descent's contact "
        "direction")
    min_aperture_m: float = Field(_GRIP.min_aperture_m, gt=0, description="001 sec 4.4.1: the minimum gap, fingers "
                                                                           "not touching (robot description)")
    close_settled_mps: float = Field(0.002, gt=0, description="not in the papers: the fingers count as stopped (pressed "
                                                               "against the object or the surface) below this speed")
    close_timeout_s: float = Field(3.0, gt=0, description="not in the papers: one close of the close-and-raise loop")
    raise_step_m: float = Field(0.01, gt=0, description="not in the papers: 'lifts up by a small amount' = 1 cm")
    max_raises: int = Field(4, ge=0, description="not in the papers: close-and-raise at most this often (4 cm)")
    lift_m: float = Field(0.10, gt=0, description="001 sec 4.4.1: move the gripper up by 10 cm")
    lift_speed_mps: float = Field(0.05, gt=0, description="not in the papers: the lift's speed")
    detect_force_n: float = Field(_GRIP.grasp_detect_force_n, gt=0,
                                  description="001 sec 4.4.1: both fingers < 1.5 N = nothing held (grasp failure)")
    raised_point_extra_m: float = Field(0.0, ge=0, description="not in the papers: the raised-point variant (001 sec "
                                                                "4.4.2) descends like the centroid grasp; kept at 0")


class EyeInHandConfig(_Frozen):
    """The 2008 eye-in-hand grasp (002 sec 4.4), ``GraspGoal.method = "eye_in_hand_2008"``. The descent,
    the close and the check run the overhead grasp's machine (`grasp.py`) with these values in place
    of 001's; where 002 gives no number, 001's is kept and the field says so."""

    camera_above_surface_m: float = Field(0.30, gt=0, description="002 sec 4.4.1: the eye-in-hand camera 30 cm above "
                                                                   "the surface at the object, the last link vertical")
    settle_s: float = Field(0.5, ge=0, description="not in the paper: the arm at rest before the frame is taken (the "
                                                    "segmentation's frame is stamped after this)")
    segment_timeout_s: float = Field(15.0, gt=0, description="not in the paper: wall seconds for perception's hand_segment "
                                                              "reply (EM on a 320x240 frame takes ~0.5-2 s on a loaded core)")
    project_on_top: bool = Field(True, description="not in the paper (it treats the view as 2D): the ellipse is projected "
                                 "onto the object's top (surface + the goal's object_height_m, the laser's estimate) rather "
                                 "than the surface itself; without a height, onto the surface")
    max_shift_m: float = Field(0.10, gt=0, description="not in the paper: a segmented centre farther than this from the "
                               "laser's point is another thing (the paper keeps the component nearest the image centre): "
                               "failure, step segment")
    lift_m: float = Field(0.04, gt=0, description="002 sec 4.4.1: lift the object by 4 cm to test the grasp")
    max_raises: int = Field(0, ge=0, description="002 sec 4.4.1: close until the pressure sensors read high enough or the "
                                                  "fingers are close to each other: one close, no raise-and-close (001's)")
    stop_force_n: float = Field(_GRIP.grasp_stop_force_n, gt=0, description="002 sec 4.4.1 says 'high enough' with no "
                                                                            "number: 001 sec 4.4.1's 8 N")
    detect_force_n: float = Field(_GRIP.grasp_detect_force_n, gt=0, description="002 sec 4.4.1 'no object present' has no "
                                                                                "number: 001 sec 4.4.1's 1.5 N")
    finger_contact_n: float = Field(1.0, gt=0, description="002 sec 4.4.1: the fingertip IR sensors 'detect a possible "
                                    "collision with the surface or the object'; the sim has no fingertip IR, so a "
                                    "fingertip contact is 001 sec 4.4.1's finger force > 1.0 N (a stand-in)")


class PlaceConfig(_Frozen):
    """Object placement (001 sec 4.5)."""

    start_above_surface_m: float = Field(0.25, gt=0, description="not in the papers: the held object's bottom starts "
                                                                  "above the surface by the grasp's 20 cm plus margin")
    lower_speed_mps: float = Field(0.04, gt=0, description="not in the papers: lowering speed")
    vertical_force_n: float = Field(2.0, gt=0, description="001 sec 4.5: the surface is a force > 2 N in the vertical "
                                                            "direction on the force-sensing fingers")
    below_surface_m: float = Field(0.01, ge=0, description="not in the papers: the fingertips this far below "
                                                            "the surface estimate with no force = placement failure")
    release_aperture_m: float = Field(_GRIP.max_aperture_m, gt=0, description="open fully to release (robot description)")
    settle_window_s: float = Field(0.3, gt=0, description="not in the papers: before lowering, the fingers' vertical "
                                   "forces over this window (robot time) are the reference of the 2 N test ...")
    settle_band_n: float = Field(0.5, gt=0, description="not in the papers: ... once each stayed within this band over "
                                 "it (a quarter of 001 sec 4.5's 2 N; the finger sensors' noise is ~0.03 N). A single "
                                 "sample taken while a rim-held bowl still swung after the approach read the swing's "
                                 "4.8 N as the surface 20 cm above it, and released the bowl there (session 18)")
    settle_timeout_s: float = Field(3.0, gt=0, description="not in the papers: lower after this long (robot time) even if "
                                    "the forces did not settle (the median of the last window is the reference; logged)")
    release_s: float = Field(1.0, gt=0, description="not in the papers: time for the fingers to open")
    retreat_m: float = Field(0.15, gt=0, description="not in the papers: straight up this far after releasing")
    centre_held_object: bool = Field(True, description=(
        "not in the papers (001 sec 4.5 lowers the gripper above the point): after a raised-point grasp given the "
        "object's centre (GraspGoal.object_centre_m), the gripper goes where the held object's centre lands on the goal -- "
        "a bowl held by its rim (the raised point, 8.5 cm off its centre) rested 6.7-9.2 cm from the goal; "
        "False: the paper's, the grasp point on the goal"))
    max_held_offset_m: float = Field(0.15, gt=0, description=(
        "not in the papers: a held offset larger than this is not trusted (the gripper goes above the goal)"))


class DeliverConfig(_Frozen):
    """Hand an object to a person (003 sec IV-B, 002 sec 4.5)."""

    release_after_s: float = Field(5.0, gt=0, description="not in the papers' numbers (002 sec 4.5: 'after a preset "
                                                           "time'): 5 s of robot time")
    pull_force_n: float = Field(3.0, gt=0, description="not in the papers: a change of the finger force by 3 N while "
                                                        "held out = a pull (above the 2.5 N collision jump's noise)")
    reach_radius_m: float = Field(0.33, gt=0, description="not in the papers: how far out the gripper is held")
    carriage_height_m: float = Field(0.80, gt=0, le=_RD.zenither.max_height_m,
                                     description="not in the papers: a comfortable height for a seated person's hands")
    max_wait_s: float = Field(30.0, gt=0, description="not in the papers: a pull-only delivery gives up after this")


class TouchConfig(_Frozen):
    """Reach out and touch (003 sec IV-A): the last link horizontal, the fingertips leading along
    the wall's normal (`touch.py`)."""

    approach_offset_m: float = Field(0.10, gt=0, description="not in the papers: start 10 cm off the wall along its normal")
    speed_mps: float = Field(0.03, gt=0, description="not in the papers: the approach speed along the normal")
    contact_force_n: float = Field(1.5, gt=0, description="not in the papers: a finger force change of 1.5 N is the "
                                                           "touch (the grasp's 1.5 N detection threshold, 001 sec 4.4.1)")
    max_travel_past_m: float = Field(0.05, gt=0, description="not in the papers: no contact 5 cm past the point = failure")
    hold_s: float = Field(1.0, gt=0, description="not in the papers: 'hold briefly'")
    settle_timeout_s: float = Field(3.0, gt=0, description="not in the papers: the contact's bounce settles into the "
                                    "band within this (robot time), or the hold failed; it was the hold's own 1 s, "
                                    "which a loaded machine's control ticks (up to 0.22 s apart) missed now and then "
                                    "(make test, session 17)")
    lookahead_s: float = Field(0.1, gt=0, description="not in the papers: the approach's set-points run 0.1 s (3 mm) ahead "
                                                      "of the arm (the joint moves' 0.3 s drove the fingertips into the "
                                                      "wall at 16-23 N before the contact was felt)")
    max_lead_m: float = Field(0.006, gt=0, description="not in the papers: ... and never more than 6 mm beyond where the "
                                                       "fingertips are (a control tick of 0.5 s of robot time at speed max "
                                                       "drove them 1.5 cm into the wall, 80 N)")
    hold_max_force_n: float = Field(5.0, gt=0, description="not in the papers: the hold keeps a finger's force between "
                                                            "contact_force_n and 5 N (`TouchHold`, aiming midway)")
    hold_gain_mps_per_n: float = Field(0.002, gt=0, description="not in the papers: the hold's admittance, 2 mm/s per N "
                                                                "off its target")
    hold_creep_mps: float = Field(0.01, gt=0, description="not in the papers: the hold's set-point moves at most 1 cm/s")
    hold_min_contact_fraction: float = Field(0.5, gt=0, le=1, description="not in the papers: the touch succeeded if a "
                                                                          "finger felt at least half contact_force_n for "
                                                                          "this share of the hold (robot time)")
    aperture_m: float = Field(0.005, ge=0, description="not in the papers: the fingers 5 mm apart, not touching each "
                                                       "other (a squeeze would mask the wall's push on the sensors), so the "
                                                       "fingertips meet the wall as one point (at 2 cm only the leading "
                                                       "finger touched, 1.9 cm to the side, when the point is off the "
                                                       "arm's axis)")


class MonitorConfig(_Frozen):
    """Collision detection with the force sensors (001 sec 4.6.3), at sensor rate in every motion."""

    finger_jump_n: float = Field(2.5, gt=0, description="001 sec 4.6.3: a change of the finger force's magnitude > 2.5 N")
    finger_signal: Literal["magnitude", "net_when_holding"] = Field(
        "magnitude", description="'magnitude' = 001 sec 4.6.3: each finger's force magnitude. 'net_when_holding' (not in "
                                 "the papers): while both fingers squeeze something (>= the grasp's 1.5 N at the "
                                 "motion's start), the change of the two sensors' vector sum: the squeeze on a held "
                                 "object cancels in it (a soft object's varies by 3-5 N as the arm moves), a contact "
                                 "with the world does not")
    forceplate_force_n: float = Field(4.0, gt=0, description="001 sec 4.6.3: deviation from the collision-free wrench > 4 N")
    forceplate_torque_nm: float = Field(2.0, gt=0, description="001 sec 4.6.3: ... or > 2 Nm")
    table_path: str = Field("services/manipulation/data/forceplate_table.json.gz",
                            description="the nearest-neighbour table of collision-free force-plate wrenches over arm "
                                        "configurations, written by `elle manip calibrate` (relative to the repository)")
    neighbours: int = Field(15, ge=1, description="not in the paper's form: the per-component median of the k nearest "
                                                  "recorded configurations' wrenches; 1 is 001 sec 4.6.3's nearest "
                                                  "neighbour (kept: `--set manipulation.monitor.neighbours=1`). With 1 "
                                                  "the reference steps by ~3 N where the nearest entry switches between "
                                                  "recorded lines 0.06-0.08 rad away (a place's approach holding an "
                                                  "object), and a calibration sample taken in a motion's start or stop "
                                                  "(2-3 N) is the reference right there; 15 is about +-0.04 rad of a "
                                                  "recorded line (0.2 s of the calibration's 5 cm/s lines). Measured, "
                                                  "`elle bench manipulation --trials 2 --collisions 3 --touches 0`, seed "
                                                  "11, session 19: false alarms 2/192 with 1, 0/192 with 15; collisions "
                                                  "3/3 with both")
    tare: bool = Field(True, description="not in the papers: subtract (measured - table) at each motion's start, so a held "
                                         "object's weight and the plate's drift are not a deviation")
    sensor_max_age_s: float = Field(0.25, gt=0, description="finger and force-plate wrenches older than this (robot time) "
                                                             "stop the arm: 25 periods of the 100 Hz sensors (at the sim's "
                                                             "speed max, 0.1 s is a few ms of wall time)")
    smoothing: int = Field(10, ge=1, description="not in the papers: the median of the last n samples (0.1 s at 100 Hz) "
                                                 "is compared (one noisy sample or a servo's jolt is not a collision)")
    tare_timeout_s: float = Field(1.0, gt=0, description="not in the papers: a motion's first set-point waits (robot time) "
                                  "up to this long for the tare's samples of the arm at rest (`smoothing` of them, 0.1 s); "
                                  "the tare taken inside the motion's start instead held that start's jolt (session 18)")
    tare_band_n: float = Field(0.5, gt=0, description="not in the papers: ... at rest = every force component of those "
                               "samples within this range (the plate's noise gives ~0.2 N); the previous motion's stop "
                               "rings for a few tenths of a second (a tare of 1.9 N taken in it, session 18)")


class MotionConfig(_Frozen):
    rate_hz: float = Field(50.0, gt=0, description="control rate (robot time): the arm state's 50 Hz")
    joint_speed_radps: float = Field(0.15, gt=0, le=_ARM.max_joint_speed_radps,
                                     description="not in the papers: the peak speed of a joint-space move's minimum-jerk "
                                                 "profile. The sim's force plate reads a horizontal force that grows with "
                                                 "the joints' speed (~4-5 N at 0.5 rad/s, ~1.3 N at 0.3 rad/s), which a table "
                                                 "over configurations alone (001 sec 4.6.3) cannot model: slow transfer "
                                                 "moves keep it below the 4 N threshold (0.25 rad/s still gave false "
                                                 "alarms up to 4.9 N)")
    lookahead_s: float = Field(0.3, gt=0, description="not in the papers: a streamed set-point runs this far ahead of "
                                                       "the profile (or 3 control ticks if longer), so a late tick (the "
                                                       "sim at speed max under load skips up to ~0.5 s of robot time) "
                                                       "does not stop the servos and jolt the force plate")
    coordinated_streaming: bool = Field(False, description="not in the papers: a streamed set-point gives each joint its "
                                                           "own slew speed (its distance over the look-ahead), so the "
                                                           "joints arrive together and the fingertips stay on the "
                                                           "motion's path. Off (the default): one speed for all, with "
                                                           "which the joints that have less to go lead and a 5 cm/s "
                                                           "descent runs 0.3-1.7 cm beside its vertical line (the "
                                                           "encoders' own FK; a towel's finger on its top). On: the "
                                                           "pads 0.24 cm p50 from the object's centre at the close, the "
                                                           "towel held 7/8; but the committed force-plate table was "
                                                           "recorded with the old streaming, and the full bench with it "
                                                           "on had two descents ended 1-5 cm above the object by the "
                                                           "plate (44/64 held against 48-49/64): not the default until "
                                                           "a calibration with it (README, session 19)")
    line_accel_mps2: float = Field(0.05, gt=0, description="not in the papers: the straight lines' acceleration (4 cm/s "
                                   "in 0.8 s), so they start and stop without a jolt. The ramp must be longer than the "
                                   "look-ahead (0.3 s): the first set-point is the profile 0.3 s on, reached at that average "
                                   "speed, so the 0.25 m/s2 before (a 0.16 s ramp) started a 4 cm/s lowering with a ~3 cm/s "
                                   "step -- a bowl held by its rim read > 2 N on the fingers at once, the place's 'surface "
                                   "felt', and was dropped 19 cm above the table (session 18)")
    line_start_rad: float = Field(0.01, gt=0, description="not in the papers: a straight line that starts with a joint "
                                  "farther than this from the line's own pose (a hand tilted by a contact, the wrist roll pi "
                                  "away, the fingertips off the line) first moves onto it by a joint move; streamed at once, "
                                  "the first set-point jumped there and jolted the force plate (a stow's raise: 4.5 N)")
    line_start_move_s: float = Field(1.0, gt=0, description="not in the papers: that joint move takes at least this long "
                                     "(robot time): a shorter one starts with the look-ahead's velocity step")
    move_timeout_s: float = Field(20.0, gt=0, description="a joint move not at its target after this fails (robot time)")
    at_target_rad: float = Field(0.02, gt=0, description="a joint move is done within this of its target on every joint")
    carriage_tolerance_m: float = Field(0.01, gt=0, description="the carriage is at its height within this")
    carriage_settle_s: float = Field(1.0, ge=0, description="not in the papers: after a carriage move, wait this long "
                                                             "(robot time) before the next motion's monitor tare: the "
                                                             "carriage's stop rings on the force plate (3.6 N seen)")
    carriage_timeout_s: float = Field(10.0, gt=0, description="robot seconds for the carriage to reach its height")
    lease_ttl_s: float = Field(2.0, gt=0, description="the arm / gripper / zenither leases held during an action")
    state_max_age_s: float = Field(0.2, gt=0, description="arm, gripper and zenither state older than this stops the arm")
    stale_grace_s: float = Field(0.5, ge=0, description=(
        "not in the papers: a stale input (past its bound: `state_max_age_s`, `monitor.sensor_max_age_s`) stops the "
        "arm at once (it holds where its last state put it), and the action waits this long (robot time) for every "
        "input to be fresh again before it fails with stale_input; fresh in time, the motion goes on. 0: fail at once "
        "(before session 22). Whole-stack tests under load lost 0.1-0.3 s of one stream now and then (CI's demo: "
        "the arm's state 0.21 s old; a touch: the fingers' wrench 0.30 s old) and failed the whole behaviour"))
    stow_q_rad: tuple[float, ...] = Field(_ARM.q_home_rad, description="the driving pose (robot description's home)")
    stowed_tolerance_rad: float = Field(0.05, gt=0, description="every joint within this of stow_q_rad: the arm is stowed "
                                        "(GripperStatus.arm_stowed)")


class ViewConfig(_Frozen):
    """A stow that keeps a point in the cameras' view (`view.py`; not in the papers)."""

    clearance_m: float = Field(0.03, ge=0, description="the folded arm and the held object pass this far outside "
                                                        "the cameras' lines of sight to the point")
    held_reach_m: float = Field(0.15, ge=0, description="a held object reaches this far past the fingertips along "
                                                         "the fingers (the overhead grasp holds it by its top; 001 sec "
                                                         "4.4.1's objects are lower than 20 cm)")
    held_radius_m: float = Field(0.05, ge=0, description="... with this half-width")
    floor_clearance_m: float = Field(0.05, ge=0, description="never lower the folded arm or the held object closer "
                                                              "than this to the floor")


class GripperStatusConfig(_Frozen):
    rate_hz: float = Field(5.0, gt=0, description="GripperStatus publication rate (and on every change)")
    holding_force_n: float = Field(_GRIP.grasp_detect_force_n, gt=0,
                                   description="001 sec 4.4.1: a finger force >= 1.5 N is something held")
    closed_margin_m: float = Field(0.001, ge=0, description="aperture within this of the minimum = closed on nothing")
    open_fraction: float = Field(0.9, gt=0, le=1, description="aperture above this fraction of the maximum = open")
    window: int = Field(5, ge=1, description="not in the papers: the median of the last n finger samples")


class ManipulationConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    workspace: WorkspaceConfig = WorkspaceConfig()
    grasp: GraspConfig = GraspConfig()
    eye_in_hand: EyeInHandConfig = EyeInHandConfig()
    place: PlaceConfig = PlaceConfig()
    deliver: DeliverConfig = DeliverConfig()
    touch: TouchConfig = TouchConfig()
    monitor: MonitorConfig = MonitorConfig()
    motion: MotionConfig = MotionConfig()
    gripper: GripperStatusConfig = GripperStatusConfig()
    view: ViewConfig = ViewConfig()
