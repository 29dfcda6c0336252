"""The executive's grasp choice (services.executive.grasp_choice): 001's grasp from a segmented
object; the eye-in-hand grasp at the click only where the scan saw a flat surface and no object
near the click (unsegmented = eye_in_hand); every other failure refused with perception's reason."""

from __future__ import annotations

import pytest

from schemas.perception import GraspReply, ObjectInfo
from services.executive.grasp_choice import choose_grasp

CLICK = (0.45, 0.12, 0.73)


def _reply(**kw) -> GraspReply:
    base = dict(scan_id="s1", ok=False, reason="no object segmented near the click", surface_height_m=0.715, flat=True,
                flat_fraction=0.0)
    return GraspReply(**{**base, **kw})


def test_a_segmented_object_gets_the_pipelines_grasp_with_the_features_point_and_centre():
    tgt = ObjectInfo(centroid_m=(0.44, 0.11, 0.73), major_axis=(1.0, 0.0, 0.0), length_m=0.1, n_points=80, top_m=0.74)
    g = _reply(ok=True, reason="", rule="centroid", grasp_m=(0.44, 0.11, 0.725), finger_yaw_rad=1.2, target=tgt, n_objects=1)
    for method in ("overhead_2009", "eye_in_hand_2008"):
        c = choose_grasp(g, CLICK, method)
        assert not c.fallback and c.goal is not None
        assert c.goal.method == method and c.goal.grasp_m == (0.44, 0.11, 0.725) and c.goal.finger_yaw_rad == 1.2
        assert c.goal.object_centre_m == (0.44, 0.11, 0.73) and c.goal.surface_height_m == 0.715


def test_nothing_segmented_on_a_flat_surface_looks_with_the_hand_camera_at_the_click():
    c = choose_grasp(_reply(), CLICK)
    assert c.fallback and c.goal is not None
    assert c.goal.method == "eye_in_hand_2008"
    assert c.goal.grasp_m == (0.45, 0.12, 0.715)       # the click's x, y on the scan's surface
    assert c.goal.surface_height_m == 0.715 and c.goal.object_height_m == 0.0
    assert "segmented nothing" in c.reason


def test_the_paper_setting_refuses_where_nothing_was_segmented():
    c = choose_grasp(_reply(), CLICK, unsegmented="refuse")
    assert c.goal is None and c.reason == "no object segmented near the click"


@pytest.mark.parametrize("kw", [
    dict(flat=False, reason="not a flat surface around the click (occupied 40% <= 25%); no object segmented near the click"),
    dict(reason="something is in the way above the grasp (overhead check)", rule="centroid", grasp_m=(0.4, 0.1, 0.72),
         finger_yaw_rad=0.0, overhead_clear=False,
         target=ObjectInfo(centroid_m=(0.4, 0.1, 0.73), major_axis=(1.0, 0.0, 0.0), length_m=0.1, n_points=50, top_m=0.8)),
])
def test_anything_but_a_flat_empty_surface_is_refused_with_perceptions_reason(kw):
    c = choose_grasp(_reply(**kw), CLICK)
    assert c.goal is None and not c.fallback and c.reason == kw["reason"]
