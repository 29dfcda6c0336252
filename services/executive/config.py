"""The executive's one typed config. Defaults are the papers' values, with their sections."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from services.executive.selection import SelectionConfig

SERVICES_NEEDED = ("sim", "interface", "perception", "navigation", "manipulation")


class SelectionSettings(BaseModel):
    """The Clickable World cascade (003 Fig. 2)."""

    model_config = ConfigDict(extra="forbid")

    floor_height_m: float = Field(0.30, gt=0.0, le=1.0, description="003 sec IV-A: a click lower than 30 cm is a floor button")
    two_step_distance_m: float = Field(1.0, gt=0.0, le=5.0, description="002 sec 4.2 / 003 sec IV: farther than 1.0 m -> drive toward it, "
                                       "stop, ask for a second click")
    object_radius_t_m: float = Field(0.15, gt=0.0, le=1.0, description="003 sec IV-D: t, the object button's radius, 'specified by the "
                                     "interface designer' (the paper gives no value; 15 cm is ours)")
    face_radius_t_f_m: float | None = Field(None, gt=0.0, le=5.0, description="003 sec IV-D: t_f; None = the interface's (002 sec 4.5: 1.0 m)")
    max_height_m: float | None = Field(None, gt=0.0, le=3.0, description="the highest click acted on; None = the carriage's top plus the "
                                       "arm's reach above it (robot description)")
    max_distance_m: float = Field(8.0, gt=0.0, description="the interface's bound on a click's distance")

    def pure(self, max_height_m: float) -> SelectionConfig:
        return SelectionConfig(floor_height_m=self.floor_height_m, two_step_distance_m=self.two_step_distance_m,
                               object_radius_t_m=self.object_radius_t_m, max_height_m=self.max_height_m or max_height_m,
                               max_distance_m=self.max_distance_m)


class MonitorSettings(BaseModel):
    """The safety monitors (DESIGN sec 7, issue 12 item 4)."""

    model_config = ConfigDict(extra="forbid")

    services: list[str] = Field(list(SERVICES_NEEDED), description="services the robot needs to act (liveliness + heartbeat)")
    heartbeat_timeout_s: float = Field(5.0, gt=0.0, description="wall seconds without a heartbeat = hung (heartbeats are sent "
                                       "every 0.5 s of wall time, so this bound is in wall time, like the supervisor's 10 s; 2 s gave false faults on a loaded 2-core machine, where a busy service's loop stalled 2.5 s)")
    gripper_max_age_s: float = Field(2.0, gt=0.0, description="robot seconds: an older gripper status = robot state unknown")
    odom_max_age_s: float = Field(0.5, gt=0.0, description="robot seconds: the click is tracked in odom on fresh odometry only")
    check_hz: float = Field(20.0, gt=0.0, description="how often the monitors run (wall)")


class Timeouts(BaseModel):
    """Robot-time bounds of each step (the sim may run faster than the wall)."""

    model_config = ConfigDict(extra="forbid")

    navigation_s: float = Field(180.0, gt=0.0)
    scan_s: float = Field(120.0, gt=0.0)
    grasp_s: float = Field(120.0, gt=0.0)
    place_s: float = Field(90.0, gt=0.0)
    deliver_s: float = Field(90.0, gt=0.0)
    touch_s: float = Field(60.0, gt=0.0)
    stow_s: float = Field(90.0, gt=0.0, description="a stow (and the carry): from a place on a low table the raise and the fold take ~32 s of robot time (session 17, elle up), past the 30 s this was")
    second_click_s: float = Field(60.0, gt=0.0, description="how long to wait for the user's second click (002 sec 4.2)")
    query_s: float = Field(20.0, gt=0.0, description="a perception / interface query (wall, like every query)")


class ExecutiveConfig(BaseModel):
    """``python -m services.executive --set selection.object_radius_t_m=0.2``"""

    model_config = ConfigDict(extra="forbid")

    selection: SelectionSettings = SelectionSettings()
    monitors: MonitorSettings = MonitorSettings()
    timeouts: Timeouts = Timeouts()
    pipeline: Literal["2009", "2008"] = Field("2009", description="2009: Coarse/Medium/Fine + the overhead grasp (001 Fig. 5); "
                                              "2008: the two-step potential-field approach, docking and the eye-in-hand grasp "
                                              "(002 Fig. 4, 7, 10)")
    second_click_view: Literal["clear", "as_is"] = Field("clear", description="not in the papers: before the two-step's "
                                                        "request, fold the arm and move the carriage so the cameras see "
                                                        "the click past the folded arm (clear), or only fold a held "
                                                        "object's arm (as_is: the carriage where navigation left it)")
    second_click_bearing_deg: float = Field(30.0, ge=0.0, le=50.0, description="not in the papers (002 sec 4.2: 'drives "
                                            "toward it until it is within 1.0 m'): for a floor click the two-step stops "
                                            "with it this far off its forward axis, out of the folded arm's way in front of the head's "
                                            "cameras (manipulation's view model: the arm and a held object hide some point "
                                            "0.9-1.1 m away, 0-1 m high, from 3 cm clear, up to 23 deg off the axis; 30 "
                                            "leaves navigation's 2 deg heading tolerance and more); 0 = facing it (the "
                                            "pipeline 2008 approach always faces it)")
    unsegmented_grasp: Literal["eye_in_hand", "refuse"] = Field("eye_in_hand", description="not in the papers: when the "
                                                                "grasp scan segments nothing near the click on a flat "
                                                                "surface (an object flatter than the laser's range "
                                                                "noise: a pill, a fork, keys), run 002's eye-in-hand "
                                                                "grasp at the click (its visual segmentation finds the "
                                                                "object by colour; grasp_choice.py); refuse = 001's "
                                                                "failure there")
    back_away_after_grasp: bool = Field(True, description="002 sec 4.5: back away 40 cm and turn 180 deg after a grasp")
    carry_view: Literal["clear", "as_is"] = Field("clear", description="not in the papers: after a grasp's back-away, "
                                                  "manipulation's carry moves the carriage (the arm as the grasp left it) "
                                                  "to where the arm and the held object hide the fewest of the "
                                                  "carry_view_* points from the head's cameras, so the next click (a "
                                                  "person's feet, a table top) is seen (clear); as_is: the carriage "
                                                  "where the back-away left it (sessions 1-9)")
    carry_view_distances_m: tuple[float, ...] = Field((0.8, 1.0, 1.5, 2.0, 3.0), min_length=1, description="the points the "
                                                      "next click may be at: this far ahead of the base (0.8-1.0 m: a "
                                                      "seated user's button at their feet beside the robot; 1.5 m only "
                                                      "until session 16, elle demo's delivery click hidden in 1 of 2 "
                                                      "runs) ...")
    carry_view_bearings_deg: tuple[float, ...] = Field((-20.0, 0.0, 20.0), min_length=1, description="... at these "
                                                       "bearings (the arm held out in front hides at most ~23 deg to "
                                                       "either side; the omni camera's side views see past it) ...")
    carry_view_heights_m: tuple[float, ...] = Field((0.0, 0.5, 1.0), min_length=1, description="... at these heights "
                                                    "(the floor, a low and a tall table top)")
    deliver_below_face_m: float = Field(0.40, ge=0.0, le=1.0, description="hold the object this far below the detected face "
                                        "(a seated person's chest; 003 sec IV-B: 'extends its hand')")
    deliver_release_after_s: float | None = Field(None, gt=0.0, description="003 sec IV-B: release after a preset time "
                                                  "(None: manipulation's default); a pull releases earlier")
    listen_when_waiting: bool = Field(True, description="while waiting for a click, the interface watches for the laser "
                                      "spot (003 sec III: the user clicks at any time); off while a behaviour runs")
    state_hz: float = Field(2.0, gt=0.0, description="ExecutiveState rate (and on every change)")
    timeline_dir: str = Field("", description="where behaviours' timelines go ('' = $ELLE_RUN_DIR/timelines, else runs/executive)")


def carry_view_points(distances_m, bearings_deg, heights_m) -> list[tuple[float, float, float]]:
    """The points (``base``) the next click may be at, for manipulation's carry: every distance
    ahead at every bearing and height (`ExecutiveConfig.carry_view_*`)."""
    return [(float(d * math.cos(math.radians(b))), float(d * math.sin(math.radians(b))), float(z))
            for d in distances_m for b in bearings_deg for z in heights_m]
