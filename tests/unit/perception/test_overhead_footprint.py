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
