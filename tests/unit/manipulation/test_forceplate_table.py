"""The committed force-plate table (001 sec 4.6.3) is the calibration through both grasps'
motions: its meta says so, and the eye-in-hand look poses (002 sec 4.4.1) over the workspace
where Fine Navigation leaves objects have recorded configurations nearby (the table recorded
along 001's motions only left half of them more than 0.12 rad from any)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from services.common.robot import RobotDescription
from services.manipulation.config import ManipulationConfig
from services.manipulation.kinematics import OutsideWorkspace, solve_camera_over
from services.manipulation.monitor import ForcePlateTable

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def table() -> ForcePlateTable:
    return ForcePlateTable.load(REPO / ManipulationConfig().monitor.table_path)


def test_the_committed_table_was_recorded_through_both_grasps_with_late_ticks_dropped(table):
    m = table.meta
    assert m.get("eye_in_hand") is True
    assert m["late_ticks"] < 0.05 * m["ticks"]     # the controller kept up (the sim at a bounded speed)
    assert not [s for s in m["skipped"] if "eye-in-hand" not in s]   # every point of 001's run reached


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
