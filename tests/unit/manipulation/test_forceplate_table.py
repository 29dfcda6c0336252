"""The committed force-plate table (001 sec 4.6.3) is the calibration through both grasps'
motions, at the grid's points and between them, and the place's approach: its meta says so, a
grasp's vertical line anywhere in the workspace has recorded configurations nearby, the eye-in-hand look poses (002 sec 4.4.1)
over the workspace where Fine Navigation leaves objects have recorded configurations nearby (the
table recorded along 001's motions only left half of them more than 0.12 rad from any), and so do
the joint moves of a place's approach from the top above one workspace point to the top above
another (the table through the grasps alone: 0.16 rad p90, where the bench's false alarms were)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from services.common.robot import RobotDescription
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import OutsideWorkspace, solve_camera_over, solve_overhead
from services.manipulation.monitor import ForcePlateTable

REPO = Path(__file__).resolve().parents[3]


def _random_workspace_xy(rng, w, arm_base) -> tuple[float, float]:
    """A uniform (radius, bearing) of the overhead workspace ``w`` (001 Fig. 8) as base x, y."""
    r, a = rng.uniform(w.radius_min_m, w.radius_max_m), math.radians(rng.uniform(-w.half_angle_deg, w.half_angle_deg))
    return (arm_base[0] + r * math.cos(a), arm_base[1] + r * math.sin(a))


@pytest.fixture(scope="module")
def table() -> ForcePlateTable:
    return ForcePlateTable.load(REPO / ManipulationConfig().monitor.table_path)


def test_the_committed_table_was_recorded_through_both_grasps_and_the_place_tour_with_late_ticks_dropped(table):
    runs = table.meta.get("runs") or [table.meta]
    grasps = [m for m in runs if m.get("grasps", True)]
    # every grid the grasps ran on, both grasps' motions there (in one run or two)
    for mid in (False, True):
        on = [m for m in grasps if bool(m.get("midpoints")) == mid]
        assert any(m.get("overhead", True) for m in on) and any(m.get("eye_in_hand") for m in on), (mid, on)
    assert any(m.get("place_visits", 0) >= 1 for m in runs)
    for m in runs:
        assert m["late_ticks"] < 0.05 * m["ticks"]     # the controller kept up (the sim at a bounded speed)
        assert not [s for s in m["skipped"] if "eye-in-hand" not in s]   # every point of 001's run reached


def test_the_place_approach_moves_have_recorded_configurations_nearby(table):
    """Random pairs of workspace points (not the bench's): the straight joint-space path of
    `ArmSession.move_joints` (minimum jerk in time, a line in joint space) from the top above one
    to the top above the other, with a random held yaw."""
    rd, cfg = RobotDescription.default(), ManipulationConfig()
    w, g = cfg.workspace, cfg.grasp
    rng = np.random.default_rng(2)
    dists = []
    for surface in (0.0, 0.715):
        carriage = surface + w.laser_above_surface_m
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        top = surface + g.start_above_surface_m

        def top_q(yaw: float) -> np.ndarray:
            return solve_overhead(_random_workspace_xy(rng, w, ab), top, yaw, carriage, rd).q_rad

        for _ in range(60):
            yaw = rng.uniform(0, math.pi)
            try:
                q0, q1 = top_q(yaw), top_q(yaw)
            except OutsideWorkspace:
                continue
            dists += [table.lookup(q0 + (q1 - q0) * s)[1] for s in np.linspace(0, 1, 21)]
    assert len(dists) > 1000
    assert float(np.percentile(dists, 90)) < PLACE_P90_MAX_RAD, np.percentile(dists, [50, 90, 100])


def test_vertical_lines_between_the_grid_points_have_recorded_configurations_nearby(table):
    """A grasp's descent and lift at a random workspace point (any yaw), not at the grid's: the
    table through the 6 x 7 grid alone left them 0.109 rad p50 / 0.176 p90 away (its bearings 15 deg
    apart); with the midpoints' lines 0.060 / 0.091."""
    rd, cfg = RobotDescription.default(), ManipulationConfig()
    w, g = cfg.workspace, cfg.grasp
    rng = np.random.default_rng(3)
    dists = []
    for surface in (0.0, 0.715):
        carriage = surface + w.laser_above_surface_m
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        for _ in range(80):
            xy = _random_workspace_xy(rng, w, ab)
            yaw = rng.uniform(0, math.pi)
            for z in np.linspace(surface, surface + g.start_above_surface_m, 6):
                try:
                    q = solve_overhead(xy, z, yaw, carriage, rd).q_rad
                except OutsideWorkspace:
                    continue
                dists.append(table.lookup(q)[1])
    assert len(dists) > 500
    assert float(np.percentile(dists, 90)) < LINE_P90_MAX_RAD, np.percentile(dists, [50, 90, 100])


def test_the_look_poses_have_recorded_configurations_nearby(table):
    rd, cfg = RobotDescription.default(), ManipulationConfig()
    rng = np.random.default_rng(1)
    dists = []
    for surface in (0.0, 0.715):
        carriage = surface + cfg.workspace.laser_above_surface_m
        ab = rd.arm_base_in_base(carriage)[:3, 3]
        for _ in range(100):
            r, a, yaw = rng.uniform(0.15, 0.32), math.radians(rng.uniform(-35, 35)), rng.uniform(0, math.pi)
            try:
                look = solve_camera_over((ab[0] + r * math.cos(a), ab[1] + r * math.sin(a)),
                                         surface + cfg.eye_in_hand.camera_above_surface_m, yaw, carriage, rd)
            except OutsideWorkspace:
                continue
            dists.append(table.lookup(look.q_rad)[1])
    assert len(dists) > 100
    assert float(np.median(dists)) < LOOK_P50_MAX_RAD, np.percentile(dists, [50, 90])


LOOK_P50_MAX_RAD = 0.10   # the table along 001 only: 0.119 rad; through the look poses: 0.081
PLACE_P90_MAX_RAD = 0.08  # the table through both grasps alone: 0.16 (offline, 300 pairs); with the tour: below
LINE_P90_MAX_RAD = 0.12   # the grid's lines alone: 0.176 (offline, 300 points); with the midpoints: 0.091
