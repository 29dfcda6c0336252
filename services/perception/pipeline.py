"""The 2009 perception steps chained per behavior, for the service to call (001 sec 4.2-4.5).

Each behavior reduces a fresh scan in the same three steps (001 sec 4.2): a VOI around the
user-selected location, the mid-level surface + objects representation, then its own
low-dimensional features. These functions do exactly that chaining, with nothing new in them,
so `service.py` only maps requests and results to messages. Bad input raises PerceptionError
with a message meant for the requester (empty cloud, NaNs, a VOI outside the scan).

    python -c "from eval.synthetic import demo_table_scan; from services.perception.pipeline import plan_grasp; import numpy as np; print(plan_grasp(demo_table_scan().points_base, np.array([0.40, 0.0, 0.76]), (0.0, 0.0)).summary())"
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.perception.config import PerceptionConfig
from services.perception import grasp
from services.perception.grasp import (FlatSurfaceResult, GraspFeature, OverheadResult, flat_surface_check,
                                       footprint_mask, grasp_feature, overhead_collision_check, placement_target)
from services.perception.navigation_features import ApproachResult, FineResult, approach_direction, fine_navigation_target
from services.perception.segmentation import SegmentationResult, closest_object, segment_objects
from services.perception.surface import PerceptionError, SurfaceResult, crop_voi, detect_surface


@dataclass(frozen=True)
class SceneResult:
    """001 sec 4.2: the VOI, its surface and the objects on it; `target` is closest to the click."""

    voi_mask: np.ndarray  # bool[M] over the input cloud
    voi_points: np.ndarray  # float32[K, 3]
    surface: SurfaceResult
    segmentation: SegmentationResult
    target: int | None  # index into segmentation.objects

    def target_points(self) -> np.ndarray | None:
        if self.target is None:
            return None
        return self.voi_points[self.segmentation.objects[self.target].index]

    def target_mask(self) -> np.ndarray:
        """bool[M] over the input cloud: the target object's points."""
        m = np.zeros(len(self.voi_mask), dtype=bool)
        if self.target is not None:
            m[np.nonzero(self.voi_mask)[0][self.segmentation.objects[self.target].index]] = True
        return m


def scene(points_base: np.ndarray, click_base: np.ndarray, cfg: PerceptionConfig = PerceptionConfig()) -> SceneResult:
    """VOI -> surface (4.2.1) -> objects (4.2.2) -> the object closest to the click (4.3.3)."""
    m, v = crop_voi(points_base, click_base, cfg.voi, cfg.surface.min_points)
    s = detect_surface(v, cfg.surface)
    seg = segment_objects(v, s, cfg.segmentation)
    return SceneResult(m, v, s, seg, closest_object(seg.objects, v, np.asarray(click_base, dtype=np.float64)))


@dataclass(frozen=True)
class GraspPlan:
    """Everything Grasp_On_Table/Floor needs from one scan (001 sec 4.4.2-4.4.3)."""

    scene: SceneResult
    flat: FlatSurfaceResult
    feature: GraspFeature | None
    overhead: OverheadResult | None

    @property
    def ok(self) -> bool:
        return self.flat.is_flat and self.feature is not None and self.overhead is not None and self.overhead.is_clear

    def summary(self) -> dict:
        f = self.feature
        return {
            "surface_height_m": self.scene.surface.height_m,
            "flat": self.flat.is_flat,
            "flat_fraction": round(self.flat.occupied_fraction, 3),
            "n_objects": len(self.scene.segmentation.objects),
            "rule": f.rule if f else None,
            "grasp_xyz_base": f.position_base.round(4).tolist() if f else None,
            "finger_axis_yaw_rad": round(f.finger_axis_yaw_rad, 4) if f else None,
            "overhead_clear": self.overhead.is_clear if self.overhead else None,
            "ok": self.ok,
        }


def plan_grasp(points_base: np.ndarray, click_base: np.ndarray, manipulator_xy,
               cfg: PerceptionConfig = PerceptionConfig(), overhead_points_base: np.ndarray | None = None,
               origins_base: np.ndarray | None = None, veil_base: np.ndarray | None = None) -> GraspPlan:
    """Flat-surface check, grasp feature of the closest object and the overhead check (001 4.4).

    The overhead check uses `overhead_points_base` (the scan "of the region above and around the
    user-selected location", 4.4.3) when given, else the same cloud; the target's own points
    are not obstacles, nor (`origins_base`: the laser's position per point of the overhead
    cloud, or one for all; `grasp.overhead_ignore_shadow`) the returns in its laser shadow.
    `veil_base` (bool per point, `veil.veil_mask` of the scan; `grasp.veil_filter` 'shadows'): the
    target's veil points are left out of the grasp feature; the overhead check's footprint is that
    of all the target's returns, veil included (from the veil-free footprint, the cuboid past the
    new grasp point met the veil: 4 of 6 sim cups vetoed by their own).
    """
    sc = scene(points_base, click_base, cfg)
    flat = flat_surface_check(points_base, click_base, sc.surface.z_top_m, cfg.voi, cfg.grasp)
    obj = sc.target_points()
    grasp_pts = obj
    if obj is not None and veil_base is not None and cfg.grasp.veil_filter == "shadows":
        keep = sc.target_mask() & ~np.asarray(veil_base, bool)
        if keep.any():  # a target made of veil points only keeps them (nothing else to grasp)
            grasp_pts = np.asarray(points_base)[keep]
    feat = grasp_feature(grasp_pts, manipulator_xy, cfg.grasp) if grasp_pts is not None else None
    over = None
    if feat is not None:
        pts = points_base if overhead_points_base is None else overhead_points_base
        # the object is not an obstacle: its segmented points, and whatever lies over its footprint
        # (all its returns, its veil too: the veil is the object's as far as the arm is concerned)
        # (the footprint is every return's cell, `GraspFeature.returns_image`: the features' image may
        # leave sparse cells out, `grasp.image_min_cell_fraction`, and their returns are the object's)
        whole = feat if grasp_pts is obj else grasp_feature(obj, manipulator_xy, cfg.grasp)
        ignore = footprint_mask(pts, whole, cfg.grasp)
        if overhead_points_base is None:
            ignore |= sc.target_mask()
        if cfg.grasp.overhead_ignore_shadow and origins_base is not None and obj is not None:
            inside, _, _ = grasp.in_sweep(pts, feat.position_base[:2], np.asarray(manipulator_xy, float),
                                          sc.surface.z_top_m, cfg.grasp)
            near = inside & ~ignore
            ignore |= grasp.shadow_mask(pts, origins_base, obj, cfg.grasp.shadow_angle_rad, np.nonzero(near)[0])
        over = overhead_collision_check(pts, feat.position_base[:2], np.asarray(manipulator_xy, dtype=np.float64),
                                        sc.surface.z_top_m, ignore, cfg.grasp)
    return GraspPlan(sc, flat, feat, over)


@dataclass(frozen=True)
class PlacePlan:
    """Deliver_To_Table from one scan (001 sec 4.5): pre-conditions and the (moved) location."""

    surface: SurfaceResult
    flat: FlatSurfaceResult
    approach: ApproachResult
    target_xy: np.ndarray
    moved: bool
    overhead: OverheadResult

    @property
    def ok(self) -> bool:
        return self.flat.is_flat and self.overhead.is_clear


def plan_place(points_base: np.ndarray, click_base: np.ndarray, manipulator_xy,
               cfg: PerceptionConfig = PerceptionConfig(), viewpoint_xy=(0.0, 0.0)) -> PlacePlan:
    """Flat + overhead pre-conditions and the 10 cm-behind-the-edge rule (001 sec 4.5)."""
    _, v = crop_voi(points_base, click_base, cfg.voi, cfg.surface.min_points)
    s = detect_surface(v, cfg.surface)
    flat = flat_surface_check(points_base, click_base, s.z_top_m, cfg.voi, cfg.grasp)
    appr = approach_direction(points_base, click_base, s.z_top_m, viewpoint_xy, cfg.medium)
    target, moved = placement_target(np.asarray(click_base)[:2], appr.front_edge_xy, cfg.grasp)
    over = overhead_collision_check(points_base, target, np.asarray(manipulator_xy, dtype=np.float64), s.z_top_m,
                                    None, cfg.grasp)
    return PlacePlan(s, flat, appr, target, moved, over)


def medium_navigation(points_base: np.ndarray, click_base: np.ndarray, cfg: PerceptionConfig = PerceptionConfig(),
                      viewpoint_xy=(0.0, 0.0)) -> tuple[SurfaceResult, ApproachResult]:
    """Surface height in the VOI (4.2.1) then the approach direction and goal (4.3.2).

    viewpoint_xy: the laser's position in base (the line-of-sight origin of the front edge).
    """
    _, v = crop_voi(points_base, click_base, cfg.voi, cfg.surface.min_points)
    s = detect_surface(v, cfg.surface)
    return s, approach_direction(points_base, click_base, s.z_top_m, viewpoint_xy, cfg.medium)


def fine_navigation(points_base: np.ndarray, click_base: np.ndarray, manipulator_xy,
                    cfg: PerceptionConfig = PerceptionConfig()) -> tuple[SceneResult, FineResult]:
    """Segment, pick the object closest to the click, aim 17 cm from its p_close (4.3.3)."""
    sc = scene(points_base, click_base, cfg)
    return sc, fine_navigation_target(sc.target_points(), click_base, manipulator_xy, cfg.fine)


__all__ = ["PerceptionError", "SceneResult", "GraspPlan", "PlacePlan", "scene", "plan_grasp", "plan_place",
           "medium_navigation", "fine_navigation"]
