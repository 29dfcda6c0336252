"""The perception service: 3D scans from the tilting laser, and the papers' features on them.

The scan action (``perception/action/scan``) positions the carriage and the tilt servo over the
hardware keys, then sweeps the servo at the speed the preset's plan gives (so a scan lasts as long
as on the robot: the line rate and the tilt speed set it), collects every `LaserScan` line with
its own tilt and carriage height, and assembles the cloud in ``base`` with the robot
description's laser mount (`scan.LineAccumulator`). With averaging (the grasp scan), the lines
that fall in one range-image row are averaged. The last scans are kept by id.

Each feature is a query on a cached scan or an inline cloud (`FeatureRequest`), computed by the
pure functions of `pipeline`, `navigation_features`, `grasp` and `safety`; a bad request (no
scan, an empty cloud, NaNs, a click outside the scan) is answered with the reason.

    python -m services.perception
"""

from __future__ import annotations

import asyncio
import collections
import math
import uuid

import numpy as np

from schemas.common import Pose2D
from schemas.hw import Image, LaserScan, Odometry, TiltCmd, TiltState, ZenitherCmd, ZenitherState
from schemas.perception import (
    ApproachReply,
    ClassifyReply,
    CoarseReply,
    FeatureRequest,
    FineReply,
    GraspReply,
    ObjectInfo,
    ObjectsReply,
    PlaceReply,
    PointCloud,
    SafetyReply,
    ScanFeedback,
    ScanGoal,
    ScanResult,
    SurfaceHypothesisInfo,
    SurfaceReply,
    Sweep2008Feedback,
    Sweep2008Goal,
    Sweep2008Result,
    HandSegmentReply,
    HandSegmentRequest,
    Locate2DReply,
    Locate2DRequest,
    WallLineReply,
)

from schemas.specs import PERCEPTION_FEATURES, PERCEPTION_HAND_SEGMENT, PERCEPTION_LOCATE_2D, PERCEPTION_SCAN, PERCEPTION_SWEEP_2008

from services.common.actions import ActionFailed, ActionServer, GoalContext
from services.common.bus import Fifo, Latest, RequestError, StaleInput
from services.common.estop import EStopEngaged, EStopWatch
from services.common.lease import Lease, LeaseLost, LeaseRefused
from services.common.robot import RobotDescription
from services.common.service import Service
from services.perception import pipeline
from services.perception.config import (
    EDGE_SCAN, GRASP_SCAN, SAFETY_SCAN, ZENITHER_SWEEP_2008, LaserConfig, PerceptionServiceConfig, ScanPreset,
)
from services.perception.classifiers import classify_table_wall, fit_wall_line, range_patch, scan_components
from services.perception.navigation_features import coarse_free_distance
from services.perception.safety import safety_screen
from services.perception.scan import LineAccumulator, Scan, TiltSweep, plan_tilt_scan
from services.perception.surface import PerceptionError, crop_voi, detect_surface
from services.perception.veil import veil_mask
from services.perception import sweep2008
from services.perception.hand_view import Intrinsics, segment_view
from services.perception.io import IO

PRESETS: dict[str, ScanPreset] = {"grasp": GRASP_SCAN, "edge": EDGE_SCAN, "safety": SAFETY_SCAN, "zenither_sweep": ZENITHER_SWEEP_2008}


class CachedScan:
    def __init__(self, scan_id: str, preset: str, scan: Scan, row_tilt: np.ndarray, row_height: np.ndarray, stamp_s: float):
        self.scan_id, self.preset, self.scan = scan_id, preset, scan
        self.row_tilt, self.row_height, self.stamp_s = row_tilt, row_height, stamp_s
        self.veil: np.ndarray | None = None  # veil.veil_mask, computed on the first grasp request


def _v3(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _v2(v) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


class PerceptionService(Service):
    """Tilting-laser scans, surfaces, objects and the task-relevant features."""

    name = "perception"
    IO = IO
    Config = PerceptionServiceConfig

    async def setup(self) -> None:
        cfg: PerceptionServiceConfig = self.config
        self.algo = cfg.algorithms
        self.rd = RobotDescription.default()
        self.laser_cfg = LaserConfig.from_robot(self.rd.laser)
        k, bus = self.keys, self.bus
        age = cfg.state_max_age_s
        self.zen = bus.subscribe(k.zenither_state, ZenitherState, Latest(), max_age_s=age)
        self.tilt = bus.subscribe(k.tilt_state, TiltState, Latest(), max_age_s=age)
        self.odom = bus.subscribe(k.base_odom, Odometry, Latest(), max_age_s=age)
        self.lease: Lease | None = None
        self.estop = EStopWatch(bus)
        self.lines_rejected = 0
        self.pub_zen = bus.publisher(k.zenither_cmd, ZenitherCmd, lane="control")
        self.pub_tilt = bus.publisher(k.tilt_cmd, TiltCmd, lane="control")
        self.pub_scan = bus.publisher(k.service("perception", "scan"), ScanResult)
        self.scans: collections.OrderedDict[str, CachedScan] = collections.OrderedDict()
        self.scan_server = ActionServer(bus, PERCEPTION_SCAN, self._scan)
        self.sweep_server = ActionServer(bus, PERCEPTION_SWEEP_2008, self._sweep2008)
        bus.answer(PERCEPTION_LOCATE_2D, self._locate_2d, max_in_flight=cfg.max_queries_in_flight)
        bus.answer(PERCEPTION_HAND_SEGMENT, self._hand_segment, max_in_flight=1)
        features = {
            "surface": (SurfaceReply, self._surface), "objects": (ObjectsReply, self._objects), "grasp": (GraspReply, self._grasp),
            "place": (PlaceReply, self._place), "approach": (ApproachReply, self._approach), "fine": (FineReply, self._fine),
            "coarse": (CoarseReply, self._coarse), "safety": (SafetyReply, self._safety),
            "classify": (ClassifyReply, self._classify), "wall_line": (WallLineReply, self._wall_line),
        }
        self.pub_features = {}
        for name, (reply, fn) in features.items():
            self.pub_features[name] = bus.publisher(k.service("perception", name), reply)
            bus.answer(PERCEPTION_FEATURES[name], self._feature(name, fn), max_in_flight=cfg.max_queries_in_flight,
                       max_request_bytes=int(cfg.max_request_mb * 1e6))

    # -- scans ------------------------------------------------------------------------------------
    async def _wait_state(self, sub, predicate, timeout_s: float, what: str):
        try:
            return await sub.wait_for(predicate, timeout_s)
        except asyncio.TimeoutError:
            raise ActionFailed(f"{what} within {timeout_s:.0f} s (is the sim or the hardware driver running?)") from None

    async def _position(self, height_m: float | None, tilt_rad: float) -> None:
        cfg: PerceptionServiceConfig = self.config
        res = math.radians(self.laser_cfg.servo_resolution_deg)
        if height_m is not None:
            self._cmd_zenither(height_m)
        self._cmd_tilt(tilt_rad, cfg.positioning_tilt_speed_radps)
        if height_m is not None:
            await self._wait_state(self.zen, lambda z: abs(z.height_m - height_m) < cfg.height_tolerance_m and not z.moving,
                                   cfg.positioning_timeout_s, f"the carriage did not reach {height_m:.3f} m")
        await self._wait_state(self.tilt, lambda t: abs(t.angle_rad - tilt_rad) <= res and not t.moving,
                               cfg.positioning_timeout_s, f"the tilt servo did not reach {math.degrees(tilt_rad):.1f} deg")

    # -- the actuators this service drives during a scan (leased: one owner at a time) --------------
    def _cmd_zenither(self, height_m: float) -> None:
        self.pub_zen.put(ZenitherCmd(header=self.header(), height_m=height_m, lease_id=self.lease.id("zenither") if self.lease else ""))

    def _cmd_tilt(self, angle_rad: float, speed_radps: float) -> None:
        self.pub_tilt.put(TiltCmd(header=self.header(), angle_rad=angle_rad, speed_radps=speed_radps,
                                  lease_id=self.lease.id("tilt") if self.lease else ""))

    def _hold_actuators(self) -> None:
        """Stop the carriage and the servo where they are (a scan that is cancelled or fails must
        not leave them moving toward the sweep's end)."""
        try:
            self._cmd_zenither(self.zen.fresh().height_m)
        except StaleInput:
            pass  # the driver holds on the lease's release anyway
        try:
            self._cmd_tilt(self.tilt.fresh().angle_rad, self.config.positioning_tilt_speed_radps)
        except StaleInput:
            pass

    def _odom_now(self) -> Pose2D:
        try:
            return self.odom.fresh().pose
        except StaleInput as exc:
            raise ActionFailed(f"cannot place the scan in odom: {exc.reason}") from None

    async def _scan(self, goal: ScanGoal, ctx: GoalContext[ScanFeedback]) -> ScanResult:
        return await self._with_actuators(lambda: self._scan_leased(goal, ctx))

    async def _with_actuators(self, run):
        """Run a scan (``run()`` makes its coroutine) with the carriage and the tilt servo leased,
        refused under the estop or on stale states; on failure the actuators hold where they are."""
        cfg: PerceptionServiceConfig = self.config
        try:
            self.estop.refuse_if_engaged("scan")
        except EStopEngaged as exc:
            raise ActionFailed(exc.reason) from None
        for sub, what in ((self.zen, "carriage"), (self.tilt, "tilt servo")):
            try:  # fail closed: no scan on states of unknown age
                await sub.wait_fresh(cfg.state_max_age_s * 4)
            except StaleInput as exc:
                raise ActionFailed(f"no current {what} state: {exc.reason} (is the sim or the hardware driver running?)") from None
        try:
            self.lease = await Lease(self.bus, self.clock, "perception", ["zenither", "tilt"], ttl_s=cfg.lease_ttl_s).acquire()
        except LeaseRefused as exc:
            raise ActionFailed(f"cannot scan: {exc.reason}") from None
        finished = False
        try:
            # fails at once when the driver (the sim) dies or the estop engages, with that reason
            result = await self.lease.guard(self.estop.guard(run(), "scan"))
            finished = True
            return result
        except LeaseLost as exc:
            raise ActionFailed(f"scan failed: {exc.reason}") from None
        except EStopEngaged as exc:
            raise ActionFailed(exc.reason) from None
        finally:
            if not finished:
                self._hold_actuators()
            lease, self.lease = self.lease, None
            await asyncio.shield(lease.release())

    async def _scan_leased(self, goal: ScanGoal, ctx: GoalContext[ScanFeedback]) -> ScanResult:
        cfg: PerceptionServiceConfig = self.config
        preset = PRESETS[goal.preset]
        updates = {}
        if goal.tilt_center_deg is not None:
            updates["tilt_center_deg"] = goal.tilt_center_deg
        if goal.hfov_deg is not None:
            updates["hfov_deg"] = goal.hfov_deg
        preset = preset.model_copy(update=updates)
        t0 = self.now()
        ctx.feedback(ScanFeedback(lines=0, expected_lines=0, phase="positioning"))
        lines = self.bus.subscribe(self.keys.laser_scan, LaserScan, Fifo(cfg.max_lines))
        try:
            if preset.kind == "zenither":
                acc, expected, odom_start = await self._zenither_sweep(preset, goal, lines, ctx)
            else:
                acc, expected, odom_start = await self._tilt_scan(preset, goal, lines, ctx)
        finally:
            lines.close()  # the servo stays where the sweep ended; the next scan positions it
        odom_end = self._odom_now()
        ctx.feedback(ScanFeedback(lines=len(acc), expected_lines=expected, phase="assembling"))
        try:
            fov = preset.line_fov_rad()
            scan = acc.finish(self.rd.laser_in_base, fov, range_min_m=self.rd.laser.range_min_m,
                              range_max_m=self.rd.laser.range_max_m, hfov_center_rad=goal.azimuth_rad)
        except ValueError as exc:
            raise ActionFailed(f"cannot assemble the scan: {exc}") from None
        _, row_tilt, row_height = acc.rows()
        scan_id = uuid.uuid4().hex[:10]
        self.scans[scan_id] = CachedScan(scan_id, goal.preset, scan, row_tilt, row_height, self.now())
        while len(self.scans) > cfg.cached_scans:
            self.scans.popitem(last=False)
        result = ScanResult(
            header=self.header("base"), scan_id=scan_id, preset=goal.preset, duration_s=self.now() - t0, lines=len(acc),
            cloud=PointCloud(header=self.header("base"), points_m=scan.points_base), range_image_m=scan.range_image_m,
            beam_angles_rad=scan.beam_angles_rad, row_tilt_rad=row_tilt, row_carriage_height_m=row_height,
            odom_start=odom_start, odom_end=odom_end)
        self.log.info("scan %s (%s): %d lines -> %d points in %.1f s", scan_id, goal.preset, len(acc), len(scan.points_base), result.duration_s)
        if self.pub_scan.matching:
            self.pub_scan.put(result)
        return result

    async def _tilt_scan(self, preset: ScanPreset, goal: ScanGoal, lines, ctx) -> tuple[TiltSweep, int, Pose2D]:
        """One continuous sweep of the tilt servo, rows = encoder readings (`scan.TiltSweep`, 001 sec 3.2)."""
        rd = self.rd
        sweep = TiltSweep(plan_tilt_scan(preset, self.laser_cfg, (rd.laser.tilt_min_rad, rd.laser.tilt_max_rad)))
        plan = sweep.plan
        height = goal.carriage_height_m if goal.carriage_height_m is not None else preset.carriage_height_m
        await self._position(height, sweep.approach_tilt_rad)
        # the laser publishes only while it sees a subscriber: wait for the stream to flow before
        # the sweep starts, or the first rows are lost to the subscription's propagation
        await self._next_line(lines, self.now())
        odom_start = self._odom_now()
        t_start = self.now()
        if plan.rows > 1:
            self._cmd_tilt(sweep.end_tilt_rad, sweep.speed_rad_s)
        max_lines = 2 * plan.n_lines + 4 * int(plan.line_rate_hz)  # a stalled servo fails the scan, not the loop
        while True:
            line = await self._next_line(lines, t_start)
            if sweep.add(line.ranges_m, line.angle_min_rad, line.angle_increment_rad, line.tilt_rad, line.carriage_height_m):
                break
            if sweep.lines_seen % 40 == 0:
                ctx.feedback(ScanFeedback(lines=len(sweep), expected_lines=plan.n_lines))
            if sweep.lines_seen > max_lines:
                raise ActionFailed(f"the tilt servo did not finish the sweep within {max_lines} lines "
                                   f"(at {math.degrees(line.tilt_rad):.1f} deg, target {math.degrees(sweep.end_tilt_rad):.1f})")
        return sweep, plan.n_lines, odom_start

    async def _zenither_sweep(self, preset: ScanPreset, goal: ScanGoal, lines, ctx) -> tuple[LineAccumulator, int, Pose2D]:
        """Laser level, carriage moved from start to end (002 sec 4.2.1): one row per line."""
        return await self._carriage_sweep(preset.carriage_start_m, preset.carriage_end_m, None, lines,
                                          lambda acc, expected: ctx.feedback(ScanFeedback(lines=len(acc), expected_lines=expected)))

    async def _carriage_sweep(self, start_m: float, end_m: float, speed_mps: float | None, lines,
                              progress) -> tuple[LineAccumulator, int, Pose2D]:
        """The laser level, the carriage moved up from ``start_m`` to ``end_m``: at the zenither's
        own speed (``speed_mps`` None, the fast pass), or slower by a ramp of targets, one per laser
        line (the slow pass of 002 sec 4.2.1: the drivers take a target height, not a speed)."""
        await self._position(start_m, 0.0)
        up = self.rd.zenither.up_speed_mps
        speed = up if speed_mps is None else min(speed_mps, up)
        expected = int(abs(end_m - start_m) / speed * self.laser_cfg.line_rate_hz)
        odom_start = self._odom_now()
        t_start = self.now()
        ramp = speed_mps is not None and speed_mps < up
        self._cmd_zenither(start_m if ramp else end_m)
        acc = LineAccumulator()
        last_h = -1.0
        max_lines = 2 * max(expected, 1) + 4 * int(self.laser_cfg.line_rate_hz)  # a stalled carriage fails the scan
        seen = 0
        while True:
            line = await self._next_line(lines, t_start)
            seen += 1
            if seen > max_lines:
                raise ActionFailed(f"the carriage did not finish the sweep within {max_lines} lines "
                                   f"(at {line.carriage_height_m:.3f} m, target {end_m:.3f} m)")
            if ramp:
                self._cmd_zenither(min(end_m, start_m + speed * (self.now() - t_start)))
            if line.carriage_height_m > last_h + 1e-4:  # skip lines taken while the carriage paused
                acc.add(line.ranges_m, line.angle_min_rad, line.angle_increment_rad, line.tilt_rad, line.carriage_height_m)
                last_h = line.carriage_height_m
            if len(acc) % 40 == 0:
                progress(acc, expected)
            if line.carriage_height_m >= end_m - self.config.height_tolerance_m:
                break
        return acc, expected, odom_start

    async def _next_line(self, lines, t_start_s: float) -> LaserScan:
        """The next laser line taken after ``t_start_s`` (a line gap is bounded in robot time)."""
        while True:
            try:
                line = await self.clock.wait_for(lines.get(), self.config.line_timeout_s, "waiting for a laser line")
            except asyncio.TimeoutError as exc:
                raise ActionFailed(f"no laser line for {self.config.line_timeout_s:.0f} s (is the laser streaming?): {exc}") from None
            if line.header.stamp_s < t_start_s:
                continue
            reason = self._line_problem(line)
            if reason is None:
                return line
            self.lines_rejected += 1
            self.count_error("laser line", ValueError(f"laser line rejected: {reason}"))

    def _line_problem(self, line: LaserScan) -> str | None:
        """Why a (schema-valid) line cannot belong to this robot's laser, or None: its beams,
        tilt and carriage height must be within the robot description's ranges."""
        rd, las = self.rd, self.rd.laser
        tol = 0.05
        if not (rd.laser.tilt_min_rad - tol <= line.tilt_rad <= rd.laser.tilt_max_rad + tol):
            return f"tilt {line.tilt_rad:.3f} rad is outside the servo's range"
        zmin, zmax = self.rd.zenither.min_height_m, self.rd.zenither.max_height_m
        if not (zmin - tol <= line.carriage_height_m <= zmax + tol):
            return f"carriage height {line.carriage_height_m:.3f} m is outside the zenither's range"
        if len(line.ranges_m) != las.n_beams:
            return f"{len(line.ranges_m)} beams, the laser has {las.n_beams}"
        if abs(line.angle_increment_rad - math.radians(las.resolution_deg)) > 1e-6:
            return f"beam spacing {math.degrees(line.angle_increment_rad):.4f} deg, the laser's is {las.resolution_deg} deg"
        return None

    # -- features ---------------------------------------------------------------------------------
    def _cached(self, req: FeatureRequest) -> CachedScan:
        if req.scan_id:
            if req.scan_id not in self.scans:
                raise RequestError(f"no cached scan {req.scan_id!r} (kept: {', '.join(self.scans)})")
            return self.scans[req.scan_id]
        if not self.scans:
            raise RequestError("no scan yet: run the scan action first, or send a cloud with the request")
        return next(reversed(self.scans.values()))

    def _cloud_for(self, req: FeatureRequest) -> tuple[str, np.ndarray]:
        if req.cloud is not None:
            if req.cloud.header.frame not in ("base", ""):
                raise RequestError(f"the cloud must be in base, not {req.cloud.header.frame!r}")
            return "inline", np.asarray(req.cloud.points_m)
        c = self._cached(req)
        return c.scan_id, c.scan.points_base

    def _origins(self, scan_id: str) -> np.ndarray | None:
        """The laser's position in base for each point of a cached scan (its row's transform); None for
        an inline cloud (where it was taken from is not known: the overhead check then ignores no shadow)."""
        c = self.scans.get(scan_id)
        if c is None:
            return None
        sc = c.scan
        return sc.row_transforms[sc.point_row][:, :3, 3]

    def _veil(self, scan_id: str) -> np.ndarray | None:
        """The veil points of a cached scan (`veil.veil_mask`, computed once per scan); None for an
        inline cloud (no range image) or with ``grasp.veil_filter`` 'none'."""
        g = self.algo.grasp
        c = self.scans.get(scan_id)
        if c is None or g.veil_filter == "none":
            return None
        if c.veil is None:
            c.veil = veil_mask(c.scan, math.radians(g.veil_min_angle_deg), g.veil_neighbour_px)
        return c.veil

    def _manipulator_xy(self, req: FeatureRequest) -> np.ndarray:
        if req.manipulator_xy_m is not None:
            return np.asarray(req.manipulator_xy_m, float)
        h = self.zen.latest.height_m if self.zen.latest is not None else self.rd.zenither.min_height_m
        return self.rd.arm_base_in_base(h)[:2, 3]

    def _viewpoint_xy(self) -> np.ndarray:
        h = self.zen.latest.height_m if self.zen.latest is not None else self.rd.zenither.min_height_m
        return self.rd.laser_in_base(h, 0.0)[:2, 3]

    def _feature(self, name: str, fn):
        async def handler(req: FeatureRequest):
            scan_id, points = self._cloud_for(req)
            click = np.asarray(req.click_m, float)
            try:
                reply = await asyncio.to_thread(fn, scan_id, points, click, req)
            except PerceptionError as exc:
                raise RequestError(str(exc)) from None
            if self.pub_features[name].matching:
                self.pub_features[name].put(reply)
            return reply

        return handler

    @staticmethod
    def _info(obj, points: np.ndarray) -> ObjectInfo:
        pts = points[obj.index]
        return ObjectInfo(centroid_m=_v3(obj.centroid_base), major_axis=_v3(obj.major_axis_base), length_m=float(obj.length_m),
                          n_points=int(len(obj.index)), top_m=float(pts[:, 2].max()) if len(pts) else float("nan"))

    def _surface(self, scan_id, points, click, req) -> SurfaceReply:
        _, voi = crop_voi(points, click, self.algo.voi, self.algo.surface.min_points)
        s = detect_surface(voi, self.algo.surface)
        return SurfaceReply(header=self.header("base"), scan_id=scan_id, height_m=s.height_m, peak_m=s.peak_m, n_max=int(s.n_max),
                            voi_points=int(len(voi)), bin_centres_m=s.bin_centres_m, counts=np.asarray(s.counts, np.int64))

    def _objects(self, scan_id, points, click, req) -> ObjectsReply:
        sc = pipeline.scene(points, click, self.algo)
        objs = [self._info(o, sc.voi_points) for o in sc.segmentation.objects]
        return ObjectsReply(header=self.header("base"), scan_id=scan_id, surface_height_m=sc.surface.height_m, objects=objs,
                            target=-1 if sc.target is None else int(sc.target))

    def _grasp(self, scan_id, points, click, req) -> GraspReply:
        plan = pipeline.plan_grasp(points, click, self._manipulator_xy(req), self.algo, origins_base=self._origins(scan_id),
                                   veil_base=self._veil(scan_id))
        f, sc = plan.feature, plan.scene
        reasons = []
        if not plan.flat.is_flat:
            reasons.append(f"not a flat surface around the click (occupied {plan.flat.occupied_fraction:.0%} <= 25%)")
        if f is None:
            reasons.append("no object segmented near the click")
        elif plan.overhead is not None and not plan.overhead.is_clear:
            reasons.append("something is in the way above the grasp (overhead check)")
        target = None if sc.target is None else self._info(sc.segmentation.objects[sc.target], sc.voi_points)
        return GraspReply(
            header=self.header("base"), scan_id=scan_id, ok=plan.ok, reason="; ".join(reasons), surface_height_m=sc.surface.height_m,
            flat=plan.flat.is_flat, flat_fraction=float(plan.flat.occupied_fraction),
            overhead_clear=None if plan.overhead is None else bool(plan.overhead.is_clear), rule=f.rule if f else None,
            grasp_m=_v3(f.position_base) if f else None, finger_yaw_rad=float(f.finger_axis_yaw_rad) if f else None,
            target=target, n_objects=len(sc.segmentation.objects))

    def _place(self, scan_id, points, click, req) -> PlaceReply:
        plan = pipeline.plan_place(points, click, self._manipulator_xy(req), self.algo, self._viewpoint_xy())
        reasons = []
        if not plan.flat.is_flat:
            reasons.append("not a flat surface around the click")
        if not plan.overhead.is_clear:
            reasons.append("something is in the way above the placement point")
        return PlaceReply(header=self.header("base"), scan_id=scan_id, ok=plan.ok, reason="; ".join(reasons),
                          surface_height_m=plan.surface.height_m, target_xy_m=_v2(plan.target_xy), moved=bool(plan.moved),
                          flat=plan.flat.is_flat, overhead_clear=bool(plan.overhead.is_clear))

    def _approach(self, scan_id, points, click, req) -> ApproachReply:
        s, a = pipeline.medium_navigation(points, click, self.algo, self._viewpoint_xy())
        return ApproachReply(header=self.header("base"), scan_id=scan_id, surface_height_m=s.height_m,
                             edge_point_xy_m=_v2(a.edge_point_xy), direction_xy=_v2(a.direction_xy), goal_xy_m=_v2(a.goal_xy),
                             goal_heading_rad=float(a.goal_heading_rad), pushed=bool(a.pushed))

    def _fine(self, scan_id, points, click, req) -> FineReply:
        _, f = pipeline.fine_navigation(points, click, self._manipulator_xy(req), self.algo)
        return FineReply(header=self.header("base"), scan_id=scan_id, p_close_xy_m=_v2(f.p_close_xy),
                         manipulator_goal_xy_m=_v2(f.manipulator_goal_xy), heading_rad=float(f.heading_rad), used_object=bool(f.used_object))

    def _laser_xyz(self, scan_id: str) -> np.ndarray:
        """Where the laser was for a cached scan (the median of its rows' laser origins), else
        where it is now."""
        c = self.scans.get(scan_id)
        if c is not None and len(c.scan.row_transforms):
            return np.median(np.asarray(c.scan.row_transforms)[:, :3, 3], axis=0)
        h = self.zen.latest.height_m if self.zen.latest is not None else self.rd.zenither.min_height_m
        return self.rd.laser_in_base(h, 0.0)[:3, 3]

    def _coarse(self, scan_id, points, click, req) -> CoarseReply:
        c = coarse_free_distance(points, click, (0.0, 0.0), self.algo.coarse, self._laser_xyz(scan_id),
                                 self.algo.corridor, self.algo.voi)
        return CoarseReply(header=self.header("base"), scan_id=scan_id, free_distance_m=float(c.free_distance_m),
                           drive_distance_m=float(c.drive_distance_m), heading_rad=float(c.heading_rad),
                           obstacle_m=None if c.obstacle_base is None else _v3(c.obstacle_base))

    def _safety(self, scan_id, points, click, req) -> SafetyReply:
        h = self.zen.latest.height_m if self.zen.latest is not None else SAFETY_SCAN.carriage_height_m
        laser_xyz = self.rd.laser_in_base(h, 0.0)[:3, 3]
        r = safety_screen(points, 0.0, (0.0, 0.0), self.algo.safety, laser_xyz)
        return SafetyReply(header=self.header("base"), scan_id=scan_id, stop=bool(r.stop), obstacle=bool(r.obstacle),
                           closest_obstacle_m=float(r.closest_obstacle_m), drop_off=bool(r.drop_off), tilt_back=bool(r.tilt_back))

    def _classify(self, scan_id, points, click, req) -> ClassifyReply:
        c = self._cached(req)
        if c.preset != "zenither_sweep":
            raise PerceptionError(f"table vs wall needs a zenither_sweep scan (003 IV-A), scan {c.scan_id} is a {c.preset} scan")
        laser_xy = self.rd.laser_in_base(float(c.row_height[0]), 0.0)[:2, 3]
        patch = range_patch(c.scan.range_image_m, c.row_height, c.scan.beam_angles_rad, click, self.algo.classifier, laser_xy)
        r = classify_table_wall(patch, self.algo.classifier)
        return ClassifyReply(header=self.header("base"), scan_id=c.scan_id, surface="table" if r.is_table else "wall",
                             max_jump_m=float(r.max_jump_m), jump_row=int(r.jump_row))

    def _wall_line(self, scan_id, points, click, req) -> WallLineReply:
        cfg: PerceptionServiceConfig = self.config
        near = (np.hypot(points[:, 0] - click[0], points[:, 1] - click[1]) <= cfg.wall_radius_m) & \
            (np.abs(points[:, 2] - click[2]) <= cfg.wall_half_height_m)
        w = fit_wall_line(points[near, :2], (0.0, 0.0))
        return WallLineReply(header=self.header("base"), scan_id=scan_id, point_xy_m=_v2(w.point_xy), normal_xy=_v2(w.normal_xy),
                             distance_m=float(w.distance_m), facing_yaw_rad=float(w.facing_yaw_rad), rms_m=float(w.rms_m),
                             n_points=int(near.sum()))

    # -- the 2008 robot (002 sec 4.2, 4.2.1) -------------------------------------------------------
    async def _sweep2008(self, goal: Sweep2008Goal, ctx: GoalContext[Sweep2008Feedback]) -> Sweep2008Result:
        """Fast full sweep -> h1*, slow sweep over h1* +- 5 cm -> h2* (002 sec 4.2.1, Eq. 1-6), the
        order and the window of `sweep2008.two_pass_surface`, each pass a real carriage sweep."""
        zs = self.rd.zenither
        lo, hi = max(goal.start_m, zs.min_height_m), min(goal.end_m, zs.max_height_m)
        if hi - lo < 0.05:
            raise ActionFailed(f"refused: the sweep's travel {goal.start_m:.3f} .. {goal.end_m:.3f} m leaves less than 5 cm "
                               f"inside the zenither's {zs.min_height_m:.3f} .. {zs.max_height_m:.3f} m (start below end)")
        click = np.asarray(goal.click_m, float)
        reach = float(np.hypot(click[0], click[1]))
        if reach > self.algo.sweep2008.urg_max_range_m:
            raise ActionFailed(f"refused: the click is {reach:.2f} m away, beyond the 2008 laser's "
                               f"{self.algo.sweep2008.urg_max_range_m:.1f} m (sweep2008.urg_max_range_m, the URG's range)")
        return await self._with_actuators(lambda: self._sweep2008_leased(goal, ctx, lo, hi, click))

    async def _sweep2008_leased(self, goal: Sweep2008Goal, ctx, lo: float, hi: float, click: np.ndarray) -> Sweep2008Result:
        cfg: PerceptionServiceConfig = self.config
        sc = self.algo.sweep2008
        fast = goal.fast_speed_mps or sc.fast_speed_m_s
        slow = goal.slow_speed_mps or sc.slow_speed_m_s
        fov = ZENITHER_SWEEP_2008.line_fov_rad()
        t0 = self.now()

        async def one_pass(k: int, start: float, end: float, speed: float, h1: float | None):
            ctx.feedback(Sweep2008Feedback(sweep=k, phase="positioning", h1_m=h1))
            lines = self.bus.subscribe(self.keys.laser_scan, LaserScan, Fifo(cfg.max_lines))
            try:
                acc, _exp, odom = await self._carriage_sweep(
                    start, end, speed, lines, lambda a, _e: ctx.feedback(Sweep2008Feedback(
                        sweep=k, phase="sweeping", lines=len(a), height_m=float(a.rows()[2][-1]), h1_m=h1)))
            finally:
                lines.close()
            ctx.feedback(Sweep2008Feedback(sweep=k, phase="scoring", lines=len(acc), height_m=end, h1_m=h1))
            try:
                scan = acc.finish(self.rd.laser_in_base, fov, range_min_m=self.rd.laser.range_min_m,
                                  range_max_m=self.rd.laser.range_max_m)
            except ValueError as exc:
                raise ActionFailed(f"cannot assemble sweep {k}: {exc}") from None
            heights = acc.rows()[2]
            laser_x = float(self.rd.laser_in_base(float(heights[0]), 0.0)[0, 3])
            try:
                res = await asyncio.to_thread(sweep2008.surface_hypotheses, scan.range_image_m, heights, scan.beam_angles_rad,
                                              click, sc, sc.urg_max_range_m, laser_x)
            except PerceptionError as exc:
                raise ActionFailed(f"perception_failed: sweep {k} ({start:.2f} .. {end:.2f} m): {exc}") from None
            return res, scan, odom, len(acc), laser_x

        # the fast pass over the whole travel (the zenither's own speed, 002 sec 3: 0.2 m/s up)
        first, scan1, odom_start, n1, _ = await one_pass(1, lo, hi, fast, None)
        lo2, hi2, _ = sweep2008.plan_refine_sweep(first.height_m, sc, (lo, hi))
        second, scan2, _, n2, laser_x = await one_pass(2, lo2, hi2, slow, first.height_m)

        def info(r: sweep2008.SweepResult, scan, n: int) -> SurfaceHypothesisInfo:
            b = r.best
            ang = scan.beam_angles_rad
            return SurfaceHypothesisInfo(height_m=float(b.height_m), bearing_start_rad=float(ang[b.col_start]),
                                         bearing_end_rad=float(ang[b.col_end]), r_mu_m=float(b.r_mu_m), F_z=float(b.F_z),
                                         F_theta=float(b.F_theta), f_p=float(b.f_p), score=float(b.score),
                                         n_hypotheses=len(r.hypotheses), lines=n)

        edge = np.asarray(second.edge_points_base, float)
        d = np.hypot(edge[:, 0] - laser_x, edge[:, 1])
        i = int(np.argmin(d))
        self.log.info("sweep2008: h1* %.3f m, h2* %.3f m, edge %.3f m at %.1f deg (%d + %d lines)", first.height_m,
                      second.height_m, d[i], math.degrees(math.atan2(edge[i, 1], edge[i, 0] - laser_x)), n1, n2)
        return Sweep2008Result(header=self.header("base"), h1_m=float(first.height_m), h2_m=float(second.height_m),
                               first=info(first, scan1, n1), second=info(second, scan2, n2),
                               edge_points_m=edge.astype(np.float32), edge_range_m=float(d[i]),
                               edge_bearing_rad=float(math.atan2(edge[i, 1], edge[i, 0] - laser_x)),
                               duration_s=self.now() - t0, odom_start=odom_start)

    def _locate_2d(self, req: Locate2DRequest) -> Locate2DReply:
        """002 sec 4.2: the line in base (its own tilt and carriage height), the components, the
        too small and too large removed, weighted by N(p_l, sigma); the heaviest one's centroid."""
        line = req.line
        problem = self._line_problem(line)
        if problem is not None:
            raise RequestError(f"not a line of this robot's laser: {problem}")
        sc = self.algo.sweep2008
        click = np.asarray(req.click_m, float)
        t = self.rd.laser_in_base(line.carriage_height_m, line.tilt_rad)
        r = np.asarray(line.ranges_m, float)
        a = line.angle_min_rad + line.angle_increment_rad * np.arange(len(r))
        ok = np.isfinite(r) & (r >= max(line.range_min_m, self.rd.laser.range_min_m)) & (r <= min(line.range_max_m, sc.urg_max_range_m))
        local = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r), np.ones_like(r)], axis=0)
        pts = (t @ local)[:3].T
        xy = np.where(ok[:, None], pts[:, :2], np.nan)  # a dropout breaks a component (scan_components)
        if not ok.any():
            return Locate2DReply(header=self.header("base"), found=False, reason="no returns in the line")
        n_comp = len(scan_components(xy, sc.component_gap_m))
        found = sweep2008.locate_object_2d(xy, click[:2], sc)
        if not found.found:
            return Locate2DReply(header=self.header("base"), found=False, n_components=n_comp,
                                 reason=f"no connected component of an object's size ({sc.object_min_size_m * 100:.0f}-"
                                        f"{sc.object_max_size_m * 100:.0f} cm, sweep2008.object_min/max_size_m) in the line")
        c = found.centroid_xy
        lx, ly = float(t[0, 3]), float(t[1, 3])
        return Locate2DReply(header=self.header("base"), found=True, centroid_xy_m=_v2(c), weight=float(found.weight),
                             n_points=int(len(found.index)), n_components=n_comp,
                             range_m=float(math.hypot(c[0] - lx, c[1] - ly)), bearing_rad=float(math.atan2(c[1] - ly, c[0] - lx)))

    async def _hand_segment(self, req: HandSegmentRequest) -> HandSegmentReply:
        """002 sec 4.4.2 on the next hand camera frame stamped at or after ``req.after_s``: EM with two
        Gaussians, the component near the centre, its 2D Gaussian; projected onto the plane through the
        frame's own camera pose (`hand_view`). The camera is subscribed only for the query (the sim
        renders it only while someone listens)."""
        cfg: PerceptionServiceConfig = self.config
        sub = self.bus.subscribe(self.keys.camera_image(req.camera), Image, Latest())
        try:
            img = await sub.wait_for(lambda m: m.header.stamp_s >= req.after_s, cfg.hand_image_timeout_s)
        except asyncio.TimeoutError:
            return HandSegmentReply(header=self.header("base"), found=False,
                                    reason=f"no {req.camera} camera frame after t = {req.after_s:.2f} s within "
                                           f"{cfg.hand_image_timeout_s:.0f} s (hand_image_timeout_s)")
        finally:
            sub.close()
        try:
            rgb = img.to_array()
        except ValueError as exc:
            raise RequestError(f"the {req.camera} image does not decode: {exc}") from None
        if rgb.ndim != 3:
            raise RequestError(f"the {req.camera} image is not a colour image ({img.encoding})")
        stamp = float(img.header.stamp_s)
        k = Intrinsics(img.intrinsics.fx, img.intrinsics.fy, img.intrinsics.cx, img.intrinsics.cy)
        v = await asyncio.to_thread(segment_view, rgb, k, np.asarray(img.T_camera_in_base, float), req.plane_height_m,
                                    self.rd, req.aperture_m, self.algo.visual)
        if not v.found:
            return HandSegmentReply(header=self.header("base"), found=False, reason=v.reason, image_stamp_s=stamp,
                                    camera_height_m=v.camera_height_m)
        e = v.ellipse
        return HandSegmentReply(header=self.header("base"), found=True, image_stamp_s=stamp, camera_height_m=v.camera_height_m,
                                center_px=_v2(v.center_px), major_axis_angle_px_rad=v.major_axis_angle_px_rad,
                                center_m=_v3(e.center_m), major_axis_yaw_rad=e.major_axis_yaw_rad,
                                sigma_major_m=e.sigma_major_m, sigma_minor_m=e.sigma_minor_m, area_px=v.area_px)
