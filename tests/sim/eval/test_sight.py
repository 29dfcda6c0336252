"""`eval.harness.sight`: the generator's line-of-sight check on the sim's own pointer ray (issue 13:
a generated scene put the robot's arm between the seated user and the phone on the floor; the
spot landed on the arm 1.38 m from the aim and the executive asked "table or wall?")."""

from __future__ import annotations

import numpy as np

from eval.harness import generate
from eval.harness.sight import _scenario, first_aim_world, pointer_hit, user_sees
from services.sim.world import SimWorld


def test_the_robots_arm_hides_the_phone_and_the_redrawn_user_sees_it():
    hidden = generate.fetch(0)[2]
    world = SimWorld(_scenario(hidden))
    try:
        target, body = first_aim_world(world)
        _, hit = pointer_hit(world, target)
        assert body == "cordless_phone" and hit.startswith("arm"), hit
    finally:
        world.close()
    assert not user_sees(hidden)
    seen = generate.fetch(0, user_sees)[2]
    assert seen["person"] != hidden["person"] and user_sees(seen)


def test_a_user_in_plain_view_is_left_where_drawn():
    d = generate.fetch(0)[0]
    assert user_sees(d)
    assert generate.to_toml(generate.fetch(0, user_sees)[0]) == generate.to_toml(d)


def test_a_floor_point_behind_the_robot_from_the_user_is_hidden_and_one_in_front_is_not():
    d = generate.clickable(0)[0]                        # drive: a floor point; the user at (-0.4, 0.7, 1.3)
    assert user_sees(d)
    hand = d["user_hand_m"]
    # the point on the far side of the robot's mast, on the line from the hand through the mast
    far = [hand[0] + (0.0 - hand[0]) * 1.6, hand[1] + (0.0 - hand[1]) * 1.6, 0.0]
    blocked = dict(d, target_point_m=far)
    world = SimWorld(_scenario(blocked))
    try:
        dist, hit = pointer_hit(world, far)
        reach = float(np.linalg.norm(np.subtract(far, world.user_hand_world())))
        assert dist < reach - 0.5 and hit not in ("world", ""), (dist, reach, hit)   # the robot, well before the floor
    finally:
        world.close()
    assert not user_sees(blocked)
