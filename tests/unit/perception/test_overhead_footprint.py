"""The overhead check (001 sec 4.4.3) does not count stray returns over the grasped object's
footprint as obstacles, and still sees a real obstacle in the swept cuboid."""

from __future__ import annotations

import numpy as np

from services.perception import pipeline
from services.perception.config import PerceptionConfig


def _scene(rng, with_obstacle: bool) -> np.ndarray:
    h = 0.735
    table = np.column_stack([rng.uniform(0.2, 0.8, 30000), rng.uniform(-0.3, 0.3, 30000), rng.normal(h, 0.002, 30000)])
    gx, gy = np.meshgrid(np.arange(0.50, 0.61, 0.005), np.arange(-0.025, 0.026, 0.005))
    box = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, h + 0.015)])      # a phone-sized box top
    strays = np.array([[0.553, 0.003, h + 0.0455], [0.555, 0.004, h + 0.0458], [0.556, 0.005, h + 0.0459]])  # noise above it
    parts = [table, box, strays]
    if with_obstacle:  # a 5 cm cube in the arm's path, between the robot and the object
        ox, oy, oz = np.meshgrid(np.arange(0.30, 0.35, 0.005), np.arange(-0.025, 0.026, 0.005), np.arange(h + 0.03, h + 0.08, 0.005))
        parts.append(np.column_stack([ox.ravel(), oy.ravel(), oz.ravel()]))
    return np.concatenate(parts).astype(np.float32)


def test_strays_over_the_object_are_not_obstacles_but_a_cube_is():
    rng = np.random.default_rng(0)
    click = np.array([0.55, 0.0, 0.75])
    clear = pipeline.plan_grasp(_scene(rng, False), click, (0.0, 0.0), PerceptionConfig())
    assert clear.feature is not None and clear.overhead is not None
    assert clear.overhead.is_clear, "returns over the object's own footprint are the object"
    blocked = pipeline.plan_grasp(_scene(rng, True), click, (0.0, 0.0), PerceptionConfig())
    assert blocked.overhead is not None and not blocked.overhead.is_clear


def _tall_object_scene(rng, laser: np.ndarray, with_obstacle: bool) -> np.ndarray:
    """A table, a 4 x 4 x 9 cm box on it, the mixed pixels of its far top edge (each on a beam from
    the laser that grazes the edge, at a range blended between the edge's and the table's behind
    it), and optionally a real obstacle: a 6 cm cube standing 6 cm behind the box, in the cuboid."""
    h, top = 0.735, 0.735 + 0.09
    table = np.column_stack([rng.uniform(0.2, 0.9, 40000), rng.uniform(-0.3, 0.3, 40000), rng.normal(h, 0.002, 40000)])
    table = table[~((table[:, 0] > 0.499) & (table[:, 0] < 0.541) & (np.abs(table[:, 1]) < 0.021))]  # hidden under the box
    gx, gy = np.meshgrid(np.arange(0.50, 0.541, 0.004), np.arange(-0.02, 0.021, 0.004))
    box_top = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, top)])
    fy, fz = np.meshgrid(np.arange(-0.02, 0.021, 0.004), np.arange(h + 0.01, top, 0.002))
    box_front = np.column_stack([np.full(fy.size, 0.50), fy.ravel(), fz.ravel()])
    edge = np.column_stack([np.full(41, 0.54), np.linspace(-0.02, 0.02, 41), np.full(41, top)])
    beams = edge - laser
    t_table = (h - laser[2]) / beams[:, 2]                        # where each grazing beam meets the table
    blend = rng.uniform(1.05, 0.9 * t_table)                      # mixed pixels: anywhere between the two
    veil = laser + beams * blend[:, None]
    parts = [table, box_top, box_front, veil]
    if with_obstacle:
        ox, oy, oz = np.meshgrid(np.arange(0.60, 0.66, 0.005), np.arange(-0.03, 0.031, 0.005), np.arange(h + 0.10, h + 0.16, 0.005))
        parts.append(np.column_stack([ox.ravel(), oy.ravel(), oz.ravel()]))
    return np.concatenate(parts).astype(np.float32)


def test_the_mixed_pixels_behind_a_tall_object_are_its_own_but_an_obstacle_behind_it_is_not():
    """The veil of blended ranges behind a tall object's silhouette lies in the cuboid at heights up
    to its top; with the laser's position they are recognised as the object's (the beam passed it),
    without it they veto the grasp (the check before); a cube behind the object, seen above it, still does."""
    rng = np.random.default_rng(3)
    laser = np.array([0.10, 0.0, 1.05])
    click = np.array([0.52, 0.0, 0.80])
    pts = _tall_object_scene(rng, laser, False)
    veil_only = pipeline.plan_grasp(pts, click, (0.0, 0.0), PerceptionConfig(), origins_base=laser)
    assert veil_only.feature is not None and veil_only.overhead.is_clear, veil_only.overhead.occupied_cells
    old = pipeline.plan_grasp(pts, click, (0.0, 0.0), PerceptionConfig())          # no laser origin given
    assert not old.overhead.is_clear, "the veil alone must be a blocking cluster, else this test shows nothing"
    off = PerceptionConfig().model_copy(update={"grasp": PerceptionConfig().grasp.model_copy(update={"overhead_ignore_shadow": False})})
    assert not pipeline.plan_grasp(pts, click, (0.0, 0.0), off, origins_base=laser).overhead.is_clear
    with_cube = pipeline.plan_grasp(_tall_object_scene(rng, laser, True), click, (0.0, 0.0), PerceptionConfig(),
                                    origins_base=laser)
    assert with_cube.feature is not None and not with_cube.overhead.is_clear


def _fringed_scene(rng) -> np.ndarray:
    """A table and an 8 x 8 x 6 cm box top; its near edge's returns spill 2 cm toward the robot, a
    few per cell (the range noise along the beam); and over that fringe, 2.5 cm above the top, a
    handful of strays the segmentation leaves out (not connected to the box)."""
    h, top = 0.735, 0.735 + 0.06
    table = np.column_stack([rng.uniform(0.2, 0.8, 30000), rng.uniform(-0.3, 0.3, 30000), rng.normal(h, 0.002, 30000)])
    table = table[~((table[:, 0] > 0.48) & (table[:, 0] < 0.58) & (np.abs(table[:, 1]) < 0.04))]
    gx, gy = np.meshgrid(np.arange(0.50, 0.58, 0.002), np.arange(-0.04, 0.04, 0.002))
    box = np.column_stack([gx.ravel(), gy.ravel(), rng.normal(top, 0.002, gx.size)])
    fringe = np.column_stack([rng.uniform(0.48, 0.50, 60), rng.uniform(-0.04, 0.04, 60), rng.normal(top, 0.002, 60)])
    strays = np.column_stack([rng.uniform(0.481, 0.489, 8), rng.uniform(-0.01, 0.01, 8), np.full(8, top + 0.025)])
    return np.concatenate([table, box, fringe, strays]).astype(np.float32)


def test_the_footprint_is_every_returns_cell_whatever_the_grasp_image_leaves_out():
    """`grasp.image_min_cell_fraction` thins the grasp feature's image (the fringe's sparse cells are
    not the object's width); the overhead check's footprint stays 001's binary image of all the
    target's returns, so the strays over the fringe are the object's, not an obstacle (clickable
    trial 36 at a3c207b: a cup vetoed by the overhead check when the footprint was the thinned image)."""
    rng = np.random.default_rng(5)
    pts = _fringed_scene(rng)
    click = np.array([0.54, 0.0, 0.80])
    cfg = PerceptionConfig()
    assert cfg.grasp.image_min_cell_fraction > 0
    plan = pipeline.plan_grasp(pts, click, (0.0, 0.0), cfg)
    assert plan.feature is not None and plan.overhead.is_clear, plan.overhead.occupied_cells
    # the grasp image itself did leave the fringe out
    assert plan.feature.image.sum() < pipeline.grasp_feature(plan.scene.target_points(), (0.0, 0.0),
                                                              cfg.grasp.model_copy(update={"image_min_cell_fraction": 0.0})).image.sum()
