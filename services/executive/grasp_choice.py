"""Which grasp to run from perception's grasp feature (pure; the executive and the bench share it).

001 sec 4.4: the grasp scan's segmentation gives the object, the grasp feature gives the grasp
point and the fingers' yaw, the overhead grasp runs (002's eye-in-hand grasp with pipeline 2008).
When the scan segments nothing near the click, 001's robot fails there: the objects of 001 Table 3
that are flatter than the laser's range noise (a pill, a straw, a plastic fork, keys, a dollar
bill: 0.1-6 mm tall against the UTM-30LX's 5-10 mm 1 sigma, sec 5.4's "flat thin objects cannot be
segmented") never reach the arm.

``unsegmented = "eye_in_hand"`` (not in the papers, the default) runs 002's eye-in-hand grasp
there instead: the hand camera 30 cm above the click on the scan's surface, the visual
segmentation (EM, 002 sec 4.4.2) finds the object by its colour against the surface, and the grasp
goes down only if the segmented object's centre is within 10 cm of the click (002's check, in
manipulation). Only where the scan saw a flat surface around the click and no object near it;
anything else (not flat, an object but the overhead check failed) is refused as before.
``unsegmented = "refuse"``: 001's behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from schemas.manipulation import GraspGoal
from schemas.perception import GraspReply

Unsegmented = Literal["refuse", "eye_in_hand"]


@dataclass(frozen=True)
class GraspChoice:
    """``goal`` None = no grasp (``reason`` says why, for the user); ``fallback``: the eye-in-hand
    grasp at the click because the scan segmented nothing."""

    goal: GraspGoal | None
    reason: str = ""
    fallback: bool = False


def choose_grasp(g: GraspReply, click_base_m, method: str = "overhead_2009",
                 unsegmented: Unsegmented = "eye_in_hand") -> GraspChoice:
    """The grasp goal (base frame) from the grasp feature ``g`` for a click at ``click_base_m``
    (base, m). ``method``: the grasp of the pipeline when an object was segmented."""
    if g.ok and g.grasp_m is not None:
        return GraspChoice(GraspGoal(grasp_m=g.grasp_m, finger_yaw_rad=g.finger_yaw_rad or 0.0,
                                     surface_height_m=g.surface_height_m, rule=g.rule or "centroid", method=method,
                                     object_centre_m=g.target.centroid_m if g.target else None))
    why = g.reason or "no object"
    if unsegmented == "eye_in_hand" and g.grasp_m is None and g.target is None and g.flat:
        x, y = float(click_base_m[0]), float(click_base_m[1])
        # the object's top is at the surface within the range noise: the view is projected there
        return GraspChoice(GraspGoal(grasp_m=(x, y, float(g.surface_height_m)), finger_yaw_rad=0.0,
                                     surface_height_m=g.surface_height_m, method="eye_in_hand_2008", object_height_m=0.0),
                           reason=f"the scan segmented nothing ({why}): the eye-in-hand grasp looks at the click",
                           fallback=True)
    return GraspChoice(None, why)
