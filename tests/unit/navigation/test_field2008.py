"""The 2008 reactive drive's pure parts (002 sec 4.2, 4.3.1): the potential-field step, the
docking edge range, the edge's normal, the docking speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.navigation.config import Field2008Config, NavigationConfig
from services.navigation.field2008 import (
    dock_speed_mps, edge_heading_rad, edge_range_m, field_step, line_xy, repulsion,
)

CFG = Field2008Config()


def test_paper_values_are_the_defaults():
    c = NavigationConfig().field2008
    assert (c.first_step_stop_m, c.object_stop_m, c.edge_stop_m, c.floor_click_max_height_m) == (1.0, 0.15, 0.12, 0.30)
    assert c.floor_laser_height_m == 0.02 and c.speed_mps == 0.5


def test_attraction_alone_drives_straight_at_the_goal_and_stops_within_the_distance():
    c = field_step((3.0, 0.0), np.zeros((0, 2)), 1.0)
    assert not c.done and c.linear_mps == pytest.approx(CFG.speed_mps) and c.angular_radps == pytest.approx(0.0)
    assert c.distance_m == pytest.approx(2.0)
    assert field_step((0.99, 0.0), np.zeros((0, 2)), 1.0).done
    # slows down over the last slow_down_m, never past the stop in one control period
    near = field_step((1.1, 0.0), np.zeros((0, 2)), 1.0)
    assert 0.0 < near.linear_mps <= 0.1 / CFG.control_dt_s and near.linear_mps < CFG.speed_mps


def test_a_goal_behind_turns_in_place_toward_it():
    c = field_step((-2.0, 0.5), np.zeros((0, 2)), 1.0)
    assert c.linear_mps == 0.0 and c.phase == "turn" and c.angular_radps > 0  # goal at +166 deg: turn left


def test_an_obstacle_near_the_path_bends_the_force_away_from_it():
    obst = np.array([[0.40, 0.06 + 0.01 * k] for k in range(10)])  # a post just ahead, slightly left
    c = field_step((3.0, 0.0), obst, 1.0)
    assert c.force_xy[1] < 0 and c.angular_radps < 0  # pushed to the right
    # farther than rho_0 from the body it does not push at all
    assert np.allclose(repulsion(np.array([[CFG.body_front_m + CFG.repulse_range_m + 0.01, 0.0]]), CFG), 0.0)
    # the closer, the harder; 10 cm from the body as hard as the unit pull
    f = lambda x: float(np.hypot(*repulsion(np.array([[x, 0.0]]), CFG)))  # noqa: E731
    assert f(CFG.body_front_m + 0.05) > f(CFG.body_front_m + 0.10) > f(CFG.body_front_m + 0.3)
    assert f(CFG.body_front_m + 0.10) == pytest.approx(CFG.attract_gain, rel=1e-6)
    # the nearest point only: ten returns of one post push as one
    assert np.allclose(repulsion(obst, CFG), repulsion(obst[:1], CFG))


def test_reference_point_and_forward_cap():
    # measured from the laser 0.3 m ahead: 0.44 m from the base = 0.14 m from the laser -> done at 15 cm
    assert field_step((0.44, 0.0), np.zeros((0, 2)), 0.15, ref_x_m=0.30).done
    assert not field_step((0.44, 0.0), np.zeros((0, 2)), 0.15, ref_x_m=0.0).done
    capped = field_step((1.0, 0.0), np.zeros((0, 2)), 0.15, ref_x_m=0.3, max_forward_m=0.0)
    assert capped.linear_mps == 0.0 and not capped.done


def test_edge_range_is_the_closest_return_in_the_corridor():
    # a level line at 0.7 m: a table edge 0.5 m ahead of the laser (laser at x 0.3), a post beside
    ang = np.radians(np.arange(-60, 60.01, 0.25))
    r = np.full(ang.shape, np.nan)
    ahead = np.abs(np.tan(ang) * 0.5) <= 0.6
    r[ahead] = 0.5 / np.cos(ang[ahead])
    tf = np.eye(4)
    tf[:3, 3] = (0.3, 0.0, 0.7)
    pts = line_xy(r, float(ang[0]), math.radians(0.25), tf)
    assert edge_range_m(pts, (0.3, 0.0), 0.2) == pytest.approx(0.5, abs=1e-6)
    side = np.array([[0.35, 0.5, 0.7]])  # beside the corridor: not the edge
    assert edge_range_m(np.vstack([pts, side]), (0.3, 0.0), 0.2) == pytest.approx(0.5, abs=1e-6)
    assert edge_range_m(np.full((5, 3), np.nan), (0.3, 0.0), 0.2) == math.inf


def test_edge_heading_is_the_normal_away_from_the_robot():
    t = np.linspace(-0.4, 0.4, 50)
    th = math.radians(20.0)
    pts = np.stack([1.0 + t * -math.sin(th), t * math.cos(th)], axis=1) + [0.0, 0.0]
    h, rms = edge_heading_rad(pts, (0.0, 0.0))
    assert math.degrees(h) == pytest.approx(20.0, abs=0.01) and rms < 1e-9
    with pytest.raises(ValueError):
        edge_heading_rad(np.zeros((1, 2)))


def test_dock_speed_is_reduced_and_zero_at_12_cm():
    assert dock_speed_mps(0.8, 0.12) == pytest.approx(CFG.dock_speed_mps)
    assert 0 < dock_speed_mps(0.15, 0.12) < CFG.dock_speed_mps
    assert dock_speed_mps(0.12, 0.12) == 0.0 and dock_speed_mps(0.05, 0.12) == 0.0
    assert dock_speed_mps(math.inf, 0.12) == 0.0
    assert CFG.dock_speed_mps <= NavigationConfig().screen.contact_speed_mps
