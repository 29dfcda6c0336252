"""The Clickable World cascade (003 Fig. 2): one test per branch, plus the refusals."""

import math

import pytest

from services.executive.selection import Context, SelectionConfig, decide

CFG = SelectionConfig()
FREE, HOLD = "Free_To_Grasp", "Object_In_Gripper"
NEAR_FLOOR = (0.8, 0.0, 0.02)
NEAR_TABLE = (0.8, 0.1, 0.72)
FAR_TABLE = (2.0, 0.3, 0.72)


def test_free_floor_click_first_asks_for_objects_then_grasps_when_one_is_within_t():
    ctx = Context(FREE, NEAR_FLOOR)
    assert decide(ctx, CFG).need == "objects"
    d = decide(ctx.with_(object_distance_m=0.05), CFG)
    assert (d.kind, d.behaviour) == ("behaviour", "Grasp_On_Floor")


def test_free_floor_click_with_no_object_within_t_follows_the_laser_point():
    ctx = Context(FREE, NEAR_FLOOR)
    assert decide(ctx.with_(object_distance_m=CFG.object_radius_t_m + 0.01), CFG).behaviour == "Follow_Laserpoint"
    assert decide(ctx.with_(object_distance_m=math.inf), CFG).behaviour == "Follow_Laserpoint"


def test_object_exactly_at_t_is_grasped():
    assert decide(Context(FREE, NEAR_FLOOR, object_distance_m=CFG.object_radius_t_m), CFG).behaviour == "Grasp_On_Floor"


def test_free_high_click_classifies_then_table_grasps_and_wall_touches():
    ctx = Context(FREE, NEAR_TABLE)
    assert decide(ctx, CFG).need == "classify"
    assert decide(ctx.with_(surface="table"), CFG).behaviour == "Grasp_On_Table"
    assert decide(ctx.with_(surface="wall"), CFG).behaviour == "Reachout_And_Touch"


def test_the_floor_threshold_is_0_3_m():
    assert decide(Context(FREE, (0.8, 0.0, 0.29)), CFG).need == "objects"
    assert decide(Context(FREE, (0.8, 0.0, 0.31)), CFG).need == "classify"


def test_far_click_asks_for_the_two_step_approach_first_in_either_state():
    assert decide(Context(FREE, FAR_TABLE), CFG).need == "two_step"
    assert decide(Context(FREE, (1.5, 0.0, 0.0)), CFG).need == "two_step"
    # holding: the face check comes first (a person is approached by the delivery itself)
    assert decide(Context(HOLD, FAR_TABLE), CFG).need == "face"
    assert decide(Context(HOLD, FAR_TABLE, face_near=False), CFG).need == "two_step"
    # after the second click the cascade goes on wherever it is
    assert decide(Context(FREE, FAR_TABLE, second_click=True), CFG).need == "classify"


def test_the_two_step_distance_is_horizontal_and_1_m():
    assert decide(Context(FREE, (0.99, 0.0, 0.72)), CFG).need == "classify"
    assert decide(Context(FREE, (0.8, 0.62, 0.72)), CFG).need == "two_step"  # hypot = 1.01


def test_holding_face_near_delivers_to_the_person():
    ctx = Context(HOLD, (2.5, 0.4, 1.1))
    assert decide(ctx, CFG).need == "face"
    assert decide(ctx.with_(face_near=True), CFG).behaviour == "Deliver_To_Person"


def test_holding_floor_click_without_a_face_follows():
    assert decide(Context(HOLD, NEAR_FLOOR, face_near=False), CFG).behaviour == "Follow_Laserpoint"


def test_holding_table_click_places_and_wall_click_is_refused_with_a_reason():
    ctx = Context(HOLD, NEAR_TABLE, face_near=False)
    assert decide(ctx, CFG).need == "classify"
    assert decide(ctx.with_(surface="table"), CFG).behaviour == "Deliver_To_Table"
    d = decide(ctx.with_(surface="wall"), CFG)
    assert d.kind == "refuse" and "wall" in d.reason


@pytest.mark.parametrize("point, words", [
    ((math.nan, 0.0, 0.5), "not a valid"),
    ((0.5, math.inf, 0.5), "not a valid"),
    ((0.8, 0.0, 2.0), "reach only"),
    ((0.8, 0.0, -0.5), "below the floor"),
    ((9.0, 0.0, 0.5), "within"),
])
def test_bad_clicks_are_refused_with_a_reason(point, words):
    d = decide(Context(FREE, point), CFG)
    assert d.kind == "refuse" and words in d.reason


def test_unknown_robot_state_is_refused():
    d = decide(Context("unknown", NEAR_TABLE), CFG)
    assert d.kind == "refuse" and "holding" in d.reason
