"""Context classifiers and pre-conditions on MuJoCo sim scans (003 IV; 001 sec 4.4.3, Fig. 11)."""

from __future__ import annotations

import numpy as np
import pytest

from services.perception.classifiers import classify_table_wall, range_patch
from services.perception.config import GRASP_SCAN
from services.perception.grasp import flat_surface_check, overhead_collision_check
from eval.simscan import sim_tilt_scan, sim_zenither_sweep
from services.perception.surface import crop_voi, detect_surface
from services.perception.sweep2008 import surface_hypotheses
from services.sim.scenario import load
from services.sim.world import SimWorld


def _world(scenario: str, x_m: float, y_m: float, yaw_deg: float, carriage_m: float) -> SimWorld:
    sc = load(scenario)
    robot = sc.robot.model_copy(update={"x_m": x_m, "y_m": y_m, "yaw_deg": yaw_deg, "carriage_height_m": carriage_m})
    return SimWorld(sc.model_copy(update={"robot": robot}))


def _laser_xy(world) -> tuple[float, float]:
    t = world.rd.laser_in_base(0.5, 0.0)
    return float(t[0, 3]), float(t[1, 3])


@pytest.fixture(scope="module")
def wall_world():
    # facing the wall of person_and_wall (y = 1.5 m, facing -y) from 0.75 m
    w = _world("person_and_wall", 0.5, 0.45, 90.0, 0.5)
    yield w
    w.close()


@pytest.fixture(scope="module")
def table_world():
    # rect_table_4 (0.735 m): front edge at x = 1.5 m, laser 0.3 m from it, in a room: a wall 1.2 m
    # behind the table's back edge. 003 IV-A's table is "free space jumps above the top"; in the
    # scenario's wall-less void the only returns above the top are grazing ones off the top itself,
    # whose blended ranges (sourced laser footprint) make the jump marginal (9.6-16.5 cm over 3 seeds)
    from services.sim.scenario import Wall

    sc = load("table1_rect_table_4")
    sc = sc.model_copy(update={"robot": sc.robot.model_copy(update={"x_m": 0.9, "carriage_height_m": 0.5}),
                               "walls": [Wall(start_m=(3.5, -2.5), end_m=(3.5, 2.5))]})
    w = SimWorld(sc)
    yield w
    w.close()


def test_table_wall_classifier_on_a_sim_table_and_wall(table_world, wall_world):
    img, h, ang = sim_zenither_sweep(table_world)
    table_click = np.array([0.65, 0.0, 0.74])  # on the top, 5 cm behind the edge (base frame)
    t = classify_table_wall(range_patch(img, h, ang, table_click, laser_xy=_laser_xy(table_world)))
    assert t.is_table
    # the 2008 Eq. 1 detector finds the same edge
    res = surface_hypotheses(img, h, ang, table_click, laser_x_m=_laser_xy(table_world)[0])
    assert abs(res.height_m - 0.735) < 0.03
    img, h, ang = sim_zenither_sweep(wall_world)
    w = classify_table_wall(range_patch(img, h, ang, np.array([1.05, 0.0, 0.6]), laser_xy=_laser_xy(wall_world)))
    assert not w.is_table and w.max_jump_m < 0.1


def test_flat_surface_check_says_no_for_a_sim_wall(wall_world):
    scan = sim_tilt_scan(wall_world, GRASP_SCAN, carriage_height_m=0.9)
    click = np.array([1.05, 0.0, 0.9])  # on the wall, base frame
    _, v = crop_voi(scan.points_base, click, min_points=50)
    s = detect_surface(v)
    r = flat_surface_check(scan.points_base, click, s.height_m)
    assert not r.is_flat and r.occupied_fraction < 0.25


def test_overhead_check_says_no_under_a_sim_table():
    """001 Fig. 11: click on the floor under the table top; scan of the region above it."""
    level = GRASP_SCAN.model_copy(update={"name": "overhead", "tilt_center_deg": 0.0})
    click = np.array([0.85, 0.0, 0.0])  # on the floor, 25 cm under the table (front edge at 0.6 m)
    results = []
    for y_m in (0.0, 1.6):  # in front of the table; then beside it (the table 0.8-2.4 m to the right)
        w = _world("table1_rect_table_4", 0.9, y_m, 0.0, 0.45)
        # the paper's 60 deg of tilt: the surface from the grasp scan (looking down), the region
        # above from the same preset centred on the horizon (pipeline.plan_grasp's overhead cloud)
        down = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=0.45)
        scan = sim_tilt_scan(w, level, carriage_height_m=0.45)
        _, v = crop_voi(down.points_base, click, min_points=50)
        z = detect_surface(v).z_top_m
        assert abs(z) < 0.02  # the floor
        r = overhead_collision_check(scan.points_base, click[:2], w.rd.arm_base_in_base(0.10)[:2, 3], z)
        results.append((scan, r))
        w.close()
    (scan, under), (_, beside) = results
    assert not under.is_clear
    hit = scan.points_base[under.colliding_index]
    assert np.median(hit[:, 2]) > 0.6  # the table's edge and underside, not floor noise
    assert beside.is_clear, beside.occupied_cells


@pytest.mark.parametrize("scenario, expect", [("table1_rect_table_4", "normal"), ("table1_round_table_1", "centre")])
def test_medium_navigation_on_sim_edge_scans(scenario, expect):
    """001 sec 4.3.2: approach normal to the edge (for a round table: towards its centre)."""
    from services.perception.config import EDGE_SCAN
    from services.perception.pipeline import medium_navigation

    w = _world(scenario, 0.7, 0.0, 0.0, 0.935)  # laser ~0.5 m from the front edge
    scan = sim_tilt_scan(w, EDGE_SCAN, carriage_height_m=0.935)
    truth = w.truth()
    phone = np.array(truth["objects"]["cordless_phone"]["pos_m"]) - [0.7, 0.0, 0.0]
    surf = next(s for s in load(scenario).surfaces if s.name == "surface")
    laser_xy = w.rd.laser_in_base(0.935, 0.0)[:2, 3]
    s, appr = medium_navigation(scan.points_base, phone + [0.0, 0.0, 0.01], viewpoint_xy=laser_xy)
    assert abs(s.height_m - (0.735 if "rect" in scenario else 0.75)) < 0.012
    if expect == "normal":
        want = np.array([1.0, 0.0])
    else:  # the normal of a circle points at its centre
        centre = np.array([surf.x_m - 0.7, surf.y_m])
        want = (centre - appr.edge_point_xy) / np.linalg.norm(centre - appr.edge_point_xy)
    angle = np.degrees(np.arccos(np.clip(appr.direction_xy @ want, -1, 1)))
    assert angle < 20.0, angle
    assert np.linalg.norm(appr.goal_xy - appr.edge_point_xy) == pytest.approx(0.40)
    w.close()


def test_safety_screen_in_the_sim():
    """001 sec 4.6.2: carriage at 0.9 m, laser tilted down; the table edge ahead is an obstacle."""
    from services.perception.config import SAFETY_SCAN
    from services.perception.safety import safety_screen

    results = []
    # table front edge 3.0 m ahead (beyond where the screen meets the floor, 0.30 + 0.9 / tan 20 deg
    # = 2.8 m: at 2.5 m its legs cut the plane 9 cm up and are rightly an obstacle), then 0.7 m ahead
    for x_m in (-1.5, 0.8):
        w = _world("table1_rect_table_4", x_m, 0.0, 0.0, 0.9)
        scan = sim_tilt_scan(w, SAFETY_SCAN, carriage_height_m=0.9)
        laser = w.rd.laser_in_base(0.9, 0.0)[:3, 3]
        results.append(safety_screen(scan.points_base, laser_xyz_base=laser))
        w.close()
    clear, blocked = results
    assert not clear.stop, (clear.obstacle_index.size, clear.drop_off_index.size, clear.pitch_back_rad)
    assert blocked.obstacle and blocked.closest_obstacle_m < 1.0


@pytest.mark.parametrize("kind", ["vitamin_bottle", "cup"])
def test_a_tall_object_on_a_table_does_not_veto_its_own_grasp(tmp_path, kind):
    """001 sec 4.4.3 on the sourced laser: the blended ranges of a tall object's silhouette (mixed
    pixels) lie behind it in the swept cuboid; they are its own returns (the beam passed the object),
    so the overhead check is clear (it was not for 10 of 12 tall objects before the laser shadow was
    ignored), and without the laser's positions the same scan is vetoed."""
    from eval.bench.manipulation import EDGE_X, RD, TABLE_H, _scenario
    from services.perception.config import PerceptionConfig
    from services.perception.pipeline import plan_grasp

    xy = (EDGE_X + 0.08, 0.0)
    path = tmp_path / "s.toml"
    path.write_text(_scenario(kind, "table", xy, 0.0, seed=0))
    w = SimWorld(load(str(path)))
    try:
        scan = sim_tilt_scan(w, GRASP_SCAN, carriage_height_m=TABLE_H + 0.20)
    finally:
        w.close()
    click = np.array([xy[0], xy[1], TABLE_H + 0.03])
    man = RD.arm_base_in_base(TABLE_H + 0.20)[:2, 3]
    origins = scan.row_transforms[scan.point_row][:, :3, 3]
    plan = plan_grasp(scan.points_base, click, man, PerceptionConfig(), origins_base=origins)
    assert plan.ok, plan.summary()
    assert not plan_grasp(scan.points_base, click, man, PerceptionConfig()).overhead.is_clear
