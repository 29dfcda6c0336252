"""Grasp feature, pre-conditions and placement (001 sec 4.4.2, 4.4.3, 4.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.config import GRASP_SCAN, GraspConfig
from services.perception.grasp import (flat_surface_check, grasp_feature, manipulator_max_height_m, min_obstacle_returns,
                                       overhead_collision_check, placement_target)
from services.perception.surface import detect_surface, voi_mask
from eval.synthetic import Box, floor_box, simulate_tilt_scan, table_boxes

RNG = np.random.default_rng(3)


def _box_points(center_xy, length_m, width_m, yaw_rad, z0=0.70, height_m=0.02, n=3000):
    """Points filling the top and sides of a box rotated by yaw (a TV remote, a book...)."""
    u = RNG.uniform(-0.5, 0.5, (n, 3)) * [length_m, width_m, height_m]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    xy = u[:, :2] @ np.array([[c, s], [-s, c]]) + center_xy
    return np.column_stack([xy, z0 + height_m / 2 + u[:, 2]]).astype(np.float32)


def _angle_between_lines(a, b):
    d = (a - b) % math.pi
    return min(d, math.pi - d)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -70.0, 90.0])
def test_long_object_is_grasped_at_centroid_across_its_major_axis(yaw_deg):
    yaw = math.radians(yaw_deg)
    pts = _box_points((0.35, 0.05), 0.18, 0.045, yaw)  # a TV remote
    g = grasp_feature(pts, (0.0, 0.0))
    assert g.rule == "centroid"
    np.testing.assert_allclose(g.position_base[:2], [0.35, 0.05], atol=0.006)
    assert _angle_between_lines(math.atan2(g.major_axis_xy[1], g.major_axis_xy[0]), yaw) < math.radians(3)
    # fingers perpendicular to the direction of maximum variance (001 Fig. 9, 10)
    assert _angle_between_lines(g.finger_axis_yaw_rad, yaw + math.pi / 2) < math.radians(3)
    assert -math.pi / 2 <= g.finger_axis_yaw_rad < math.pi / 2
    assert g.variance_major_m2 > 5 * g.variance_minor_m2  # (18 cm / ~5 cm)^2 ~ 9-16
    assert 0.04 <= g.width_minor_m <= 0.08  # 4.5 cm, widened by the 1 cm cells when rotated


def _bowl(center_xy, radius_m=0.08, z0=0.70, n=4000):
    """A bowl: a rim 6 cm high around a floor 1 cm high (wider than the gripper)."""
    a = RNG.uniform(0, 2 * math.pi, n)
    rim = RNG.uniform(0, 1, n) < 0.5
    r = np.where(rim, radius_m * RNG.uniform(0.93, 1.0, n), radius_m * np.sqrt(RNG.uniform(0, 0.6, n)))
    z = np.where(rim, z0 + 0.06 - RNG.uniform(0, 0.003, n), z0 + 0.01)
    return np.column_stack([center_xy[0] + r * np.cos(a), center_xy[1] + r * np.sin(a), z]).astype(np.float32)


def test_wide_object_uses_the_raised_point_closest_to_the_manipulator():
    centre = np.array([0.40, 0.10])
    manip = np.array([0.05, -0.10])
    pts = _bowl(centre)
    g = grasp_feature(pts, manip)
    assert g.rule == "raised_point"
    assert g.width_minor_m > 0.12
    top = pts[:, 2].max()
    assert g.position_base[2] >= top - 0.005
    # on the rim, on the side facing the manipulator
    expected = centre + 0.08 * (manip - centre) / np.linalg.norm(manip - centre)
    np.testing.assert_allclose(g.position_base[:2], expected, atol=0.012)
    # no rim point in the 5 mm band is closer to the manipulator
    band = pts[pts[:, 2] >= top - 0.005]
    assert np.linalg.norm(g.position_base[:2] - manip) <= np.linalg.norm(band[:, :2] - manip, axis=1).min() + 1e-9
    # fingers along centroid -> grasp point
    v = g.position_base[:2] - g.centroid_xy
    assert _angle_between_lines(g.finger_axis_yaw_rad, math.atan2(v[1], v[0])) < 1e-9


def test_gripper_opening_is_the_threshold():
    pts = _box_points((0.3, 0.0), 0.25, 0.10, 0.0, n=4000)
    assert grasp_feature(pts, (0, 0)).rule == "centroid"
    assert grasp_feature(pts, (0, 0), GraspConfig(gripper_opening_m=0.09)).rule == "raised_point"


def _spilled_towel(center_xy=(0.35, 0.0), length_m=0.16, width_m=0.10, z0=0.70, height_m=0.03, n=6000, spill=0.03):
    """A 16 x 10 cm towel's top as the laser sees it: the returns on the top, and ``spill`` of them
    spread 1-2 cm past its long edges (the range noise along steep beams: a few per cell)."""
    u = RNG.uniform(-0.5, 0.5, (n, 2)) * [length_m, width_m]
    k = int(spill * n)
    side = RNG.choice([-1.0, 1.0], k)
    u[:k, 1] = side * (width_m / 2 + RNG.uniform(0.0, 0.02, k))
    z = z0 + height_m + RNG.normal(0.0, 0.003, n)
    return np.column_stack([u[:, 0] + center_xy[0], u[:, 1] + center_xy[1], z]).astype(np.float32)


def test_cells_of_a_few_spilled_returns_do_not_widen_the_object():
    """001's binary image marks any cell with a return: the 10 cm towel's spilled returns make it
    12 cm or more across, the raised-point rule, a corner. With ``image_min_cell_fraction`` (0.25, the
    default) those sparse cells are empty: the centroid rule, across the towel's 10 cm."""
    pts = _spilled_towel()
    paper = grasp_feature(pts, (0.0, 0.0), GraspConfig(image_min_cell_fraction=0.0))
    assert paper.width_minor_m >= 0.12 and paper.rule == "raised_point"
    g = grasp_feature(pts, (0.0, 0.0))
    assert GraspConfig().image_min_cell_fraction == 0.25
    assert g.rule == "centroid" and 0.095 <= g.width_minor_m <= 0.115, g.width_minor_m
    np.testing.assert_allclose(g.position_base[:2], [0.35, 0.0], atol=0.005)
    # a cell counts by its share of the median cell's returns, so a sparser scan is the same image
    assert grasp_feature(pts[::4], (0.0, 0.0)).rule == "centroid"


@pytest.fixture(scope="module")
def table_and_wall_scans():
    h = 0.735
    table = simulate_tilt_scan([floor_box(), *table_boxes(h, 0.25)], GRASP_SCAN, carriage_height_m=h + 0.2, seed=11)
    wall_box = Box((0.55, -2.0, 0.0), (0.65, 2.0, 2.5), "wall")
    handle = Box((0.50, -0.06, 0.98), (0.55, 0.06, 1.00), "handle")  # a lever handle on a door
    wall = simulate_tilt_scan([floor_box(), wall_box], GRASP_SCAN, carriage_height_m=1.0, seed=12)
    door = simulate_tilt_scan([floor_box(), wall_box, handle], GRASP_SCAN, carriage_height_m=1.0, seed=13)
    return table, wall, door


def _flat(sim, click):
    p = sim.points_base
    s = detect_surface(p[voi_mask(p, click)])
    return flat_surface_check(p, click, s.height_m)


def test_flat_surface_check_says_yes_for_a_table_and_no_for_a_wall_or_door_handle(table_and_wall_scans):
    table, wall, door = table_and_wall_scans
    t = _flat(table, np.array([0.42, 0.0, 0.74]))
    assert t.is_flat and t.occupied_fraction > 0.5
    w = _flat(wall, np.array([0.55, 0.0, 1.10]))
    assert not w.is_flat and w.occupied_fraction < 0.25
    d = _flat(door, np.array([0.50, 0.0, 0.99]))
    assert not d.is_flat and d.occupied_fraction < 0.25


UP_SCAN = GRASP_SCAN.model_copy(update={"name": "overhead", "tilt_center_deg": -20.0})
"""The grasp scan tilted to look "above and around the user-selected location" (001 sec 4.4.3):
-50..10 deg. Its 60 deg of tilt (the paper's) no longer also sees the floor at the click, so the
surface comes from the grasp scan, as in `pipeline.plan_grasp(overhead_points_base=...)`."""


def _overhead(boxes, seed):
    grasp = simulate_tilt_scan(boxes, GRASP_SCAN, carriage_height_m=0.20, seed=seed).points_base
    p = simulate_tilt_scan(boxes, UP_SCAN, carriage_height_m=0.20, seed=seed + 100).points_base
    z_top = detect_surface(grasp[voi_mask(grasp, (0.45, 0.0, 0.0))]).z_top_m
    return p, overhead_collision_check(p, np.array([0.45, 0.0]), np.array([0.0, 0.0]), z_top)


def test_overhead_check_says_no_under_a_table_and_yes_on_open_floor():
    """001 Fig. 11: a click on the floor under a table top."""
    p, under = _overhead([floor_box(), *table_boxes(0.70, 0.30)], seed=5)
    assert not under.is_clear
    hit = p[under.colliding_index]
    assert len(hit) > 50 and np.all((hit[:, 2] > 0.62) & (hit[:, 2] < 0.75))  # the table top slab (0.67-0.70 m)
    _, clear = _overhead([floor_box()], seed=6)
    assert clear.is_clear and clear.occupied_cells == 0


def test_overhead_cuboid_geometry_and_ignored_object():
    cfg = GraspConfig()
    grasp, base = np.array([0.30, 0.0]), np.array([0.0, 0.0])
    assert cfg.sweep_min_cluster_points == min_obstacle_returns() == 5  # derived, not chosen
    # an obstacle: 5 returns in two adjacent cells, within length 0.30 + 0.10 and half width 0.10
    obstacle = [[0.385, 0.085, 0.505], [0.386, 0.086, 0.506], [0.387, 0.084, 0.507], [0.395, 0.085, 0.505],
                [0.396, 0.086, 0.509]]
    outside = [[0.41, 0.0, 0.5], [0.2, 0.11, 0.5], [0.2, 0.0, 0.01], [0.2, 0.0, 0.95]]
    pts = np.array(obstacle + outside + [[0.1, 0.0, 0.3]], np.float32)  # last: alone in its cell
    r = overhead_collision_check(pts, grasp, base, 0.0, config=cfg)
    assert not r.is_clear and sorted(r.colliding_index) == [0, 1, 2, 3, 4] and r.occupied_cells == 2
    r2 = overhead_collision_check(pts, grasp, base, 0.0, ignore_mask=np.array([1] * 5 + [0] * 5, bool))
    assert r2.is_clear
    assert r.corners_base.shape == (8, 3)
    # the cuboid's height is the robot description's bound on the arm (0.9415 m), minus the 2 cm clearance
    np.testing.assert_allclose(np.ptp(r.corners_base, axis=0), [0.40, 0.20, manipulator_max_height_m() - 0.02], atol=1e-9)


def test_stray_returns_do_not_veto_an_overhead_grasp():
    """Issue 9: two cells holding two stray edge returns each (behind a tall bottle) vetoed a clear
    grasp. 4 returns in two clusters are below the evidence a 2 cm obstacle leaves (5): clear.
    Even 4 in one cluster is clear; a 5th return in the cluster makes it an obstacle."""
    grasp, base = np.array([0.30, 0.0]), np.array([0.0, 0.0])
    strays = np.array([[0.25, 0.05, 0.30], [0.255, 0.052, 0.301], [0.32, -0.06, 0.45], [0.321, -0.061, 0.452]], np.float32)
    assert overhead_collision_check(strays, grasp, base, 0.0).is_clear
    four = np.array([[0.25, 0.05, 0.30], [0.255, 0.052, 0.301], [0.262, 0.05, 0.305], [0.265, 0.055, 0.309]], np.float32)
    assert overhead_collision_check(four, grasp, base, 0.0).is_clear
    five = np.vstack([four, [[0.268, 0.058, 0.312]]]).astype(np.float32)
    assert not overhead_collision_check(five, grasp, base, 0.0).is_clear


def test_a_few_dozen_strays_do_not_flip_the_flat_check(table_and_wall_scans):
    """Flat needs > 1/4 of the 400 2 cm cells: 40 stray returns in the band cannot make a wall flat."""
    _, wall, _ = table_and_wall_scans
    click = np.array([0.55, 0.0, 1.10])
    rng = np.random.default_rng(0)
    strays = np.column_stack([rng.uniform(0.35, 0.75, 40), rng.uniform(-0.2, 0.2, 40), rng.uniform(1.0, 1.2, 40)])
    p = np.vstack([wall.points_base, strays]).astype(np.float32)
    s = detect_surface(p[voi_mask(p, click)])
    assert not flat_surface_check(p, click, s.z_top_m).is_flat


def test_placement_target_moves_to_10cm_behind_the_edge():
    edge = np.column_stack([np.full(21, 0.50), np.linspace(-0.2, 0.2, 21)])
    t, moved = placement_target(np.array([0.55, 0.0]), edge)
    assert moved
    np.testing.assert_allclose(t, [0.60, 0.0], atol=1e-9)
    t2, moved2 = placement_target(np.array([0.65, 0.02]), edge)
    assert not moved2 and np.allclose(t2, [0.65, 0.02])
