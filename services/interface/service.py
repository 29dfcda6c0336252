"""The interface service: laser-pointer clicks, clicks from any client, faces.

Clicks from any client arrive on ``interface/click/in`` (FIFO), are validated
(`geometry.validate_click`) and answered on ``interface/click/status``; accepted ones are
republished on ``interface/click`` with the two-step approach flag (002 sec 4.2).

Laser clicks (002 sec 4.1): while listening (a `ClickRequest`, a `ListenCmd`, or
``listen_at_start``), the omni camera's views (front and sides: 240 deg, ``omni_cameras``) are
watched by a temporal spot detector each; a confirmed spot
gives a ray, the stereo head is turned to it and holds still for a dwell of stereo pairs; the spot
is found in both images of each pair by the temporal cue (it rises above its minimum over the
dwell, a static green object does not), triangulated, and the median over the dwell is published
like any click, with ``source = "laser"`` (`stereo.locate_spot_dwell`, issue 9). Cameras are
subscribed only while watching or looking for faces, so an idle interface costs no renders.

Faces (002 sec 4.5, 003 sec IV-B): the query ``interface/query/face_near`` turns the head toward
the point, runs the Viola-Jones cascade on both stereo images, triangulates the faces and
answers whether one lies within the cylinder of radius t_f around the point.

    python -m services.interface --set listen_at_start=true
"""

from __future__ import annotations

import asyncio
import json
import math
import os

import numpy as np

from schemas.click import Click, ClickRequest, ClickStatus, PixelClick
from schemas.common import Header
from schemas.hw import Image, Odometry, PanTiltCmd, PanTiltState
from schemas.interface import (
    FaceNearReply,
    FaceNearRequest,
    FaceObservation,
    Faces,
    InterfaceState,
    ListenCmd,
    SpotObservation,
)

from schemas.perception import ScanGoal
from schemas.specs import INTERFACE_FACE_NEAR, PERCEPTION_SCAN
from services.common.actions import ActionClient
from services.common.aio import within
from services.common.bus import Fifo, Latest
from services.common.lease import Lease
from services.common.robot import RobotDescription
from services.common.service import Service
from services.common.state_dir import resolve_state_dir
from services.interface.config import InterfaceServiceConfig
from services.interface.faces import FaceDetector, face_near, faces_3d, one_sided_face_aim
from services.interface.geometry import (
    CameraIntrinsics, aim_pan_tilt, approach_decision, pair_centre, pixel_click_to_point, pixel_rays, validate_click,
)
from services.interface.spot import SpotDetector
from services.interface.stereo import StereoView, locate_spot_dwell, plan_look
from services.interface.io import IO


PENDING_FILE = "interface_pending_request.json"
"""In the run folder while a click request is being served (its id), so that a restarted
interface reports it lost to its requester."""


def _intrinsics(img: Image) -> CameraIntrinsics:
    k = img.intrinsics
    return CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, img.width, img.height)


def _vec(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class InterfaceService(Service):
    """Laser pointer, clicks from clients, faces."""

    name = "interface"
    IO = IO
    Config = InterfaceServiceConfig

    async def setup(self) -> None:
        cfg: InterfaceServiceConfig = self.config
        self.algo = cfg.algorithms
        self.robot = RobotDescription.default()
        k, bus = self.keys, self.bus
        self.pub_click = bus.publisher(k.click, Click, block=True)
        self.pub_status = bus.publisher(k.click_status, ClickStatus, block=True)
        self.pub_state = bus.publisher(k.interface_state, InterfaceState)
        self.pub_spot = bus.publisher(k.interface_spot, SpotObservation)
        self.pub_faces = bus.publisher(k.interface_faces, Faces)
        self.pub_pantilt = bus.publisher(k.pantilt_cmd, PanTiltCmd, lane="control")
        self.pantilt = bus.subscribe(k.pantilt_state, PanTiltState, Latest())
        self.odom = bus.subscribe(k.base_odom, Odometry, Latest())
        bus.subscribe(k.click_in, Click, Fifo(64), self._on_client_click)
        bus.subscribe(k.pixel_click, PixelClick, Fifo(16), self._on_pixel_click)
        self.scan_client = ActionClient(bus, PERCEPTION_SCAN)
        self.head_lease: Lease | None = None  # the stereo head is this service's: leased on first use
        bus.subscribe(k.click_request, ClickRequest, Fifo(16), self._on_request)
        bus.subscribe(k.interface_listen, ListenCmd, Fifo(16), self._on_listen)
        bus.answer(INTERFACE_FACE_NEAR, self._face_near)
        self.detectors = {name: SpotDetector(self.algo.spot) for name in self.config.omni_cameras}
        self.faces = FaceDetector(self.algo.face)
        self.mode = "idle"
        self.listen_until: float | None = None  # robot time; inf = until told
        self.request_id = ""
        self.published = 0
        self.frames_watched = 0
        self.last_frame_stamp_s = -1.0
        self.rejected = 0
        self.last_reason = ""
        self._head_lock = asyncio.Lock()
        self._wake = asyncio.Event()
        opts = self.bus_options
        state_dir = resolve_state_dir(cfg.state_dir, opts.namespace, opts.connect + opts.listen)
        self.pending_file = state_dir / PENDING_FILE if state_dir is not None else None
        self._report_lost_request()
        if cfg.listen_at_start:
            self._start_listening(float("inf"), "", "listen_at_start")
        self.spawn(self._laser_loop(), name="laser")
        self.spawn(self._state_loop(), name="state")

    # -- state --------------------------------------------------------------------------------
    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self._publish_state()

    def _publish_state(self) -> None:
        self.pub_state.put(InterfaceState(
            header=self.header(), mode=self.mode, listening=self.listen_until is not None, request_id=self.request_id,
            clicks_published=self.published, clicks_rejected=self.rejected, last_reason=self.last_reason,
            omni_frames_watched=self.frames_watched, last_omni_stamp_s=self.last_frame_stamp_s))

    async def _state_loop(self) -> None:
        while True:
            self._publish_state()
            await asyncio.sleep(1.0)  # wall: a status rate, not robot timing

    # -- click requests: always answered (a click, or a ClickStatus saying why not) ----------------
    def _end_request(self, reason: str) -> None:
        """The pending request ends without a click: tell the requester (a ClickStatus with the
        request's id, not accepted, and why)."""
        if self.request_id:
            self.pub_status.put(ClickStatus(header=self.header(), id=self.request_id, accepted=False, reason=reason))
            self.log.info("click request %s ended without a click: %s", self.request_id, reason)
        self._persist_request("", "")

    def _persist_request(self, request_id: str, reason: str) -> None:
        if self.pending_file is None:
            return
        try:
            if not request_id:
                self.pending_file.unlink(missing_ok=True)
                return
            tmp = self.pending_file.with_suffix(".tmp")
            tmp.write_text(json.dumps({"id": request_id, "reason": reason}))
            os.replace(tmp, self.pending_file)
        except OSError as exc:
            self.log.error("cannot persist the pending click request in %s: %s", self.pending_file, exc)

    def _report_lost_request(self) -> None:
        """At start: a request a previous interface was serving when it died is reported lost."""
        if self.pending_file is None or not self.pending_file.exists():
            return
        try:
            rid = str(json.loads(self.pending_file.read_text()).get("id", ""))
        except (OSError, ValueError, AttributeError):
            rid = ""
        if rid:
            self.request_id = rid
            self._end_request("lost: the interface restarted while serving this click request; ask again")
            self.request_id = ""
        self._persist_request("", "")

    def _start_listening(self, until: float, request_id: str, why: str) -> None:
        if request_id and self.request_id and self.request_id != request_id:
            self._end_request(f"superseded by click request {request_id}")
        self.listen_until = until
        self.request_id = request_id or self.request_id  # a listen command keeps a pending request
        self._persist_request(self.request_id, why)
        self._reset_detectors()
        self.log.info("watching for the laser spot (%s)", why)
        self._wake.set()
        self._publish_state()

    def _stop_listening(self, why: str) -> None:
        if self.listen_until is not None:
            self.log.info("stopped watching for the laser spot (%s)", why)
        if why != "click received":
            self._end_request(why)
        self._persist_request("", "")
        self.listen_until = None
        self.request_id = ""
        self._publish_state()

    def _on_request(self, req: ClickRequest) -> None:
        self._start_listening(self.now() + req.timeout_s, req.id, f"click requested: {req.reason}")

    def _on_listen(self, cmd: ListenCmd) -> None:
        if cmd.on:
            until = self.now() + cmd.timeout_s if cmd.timeout_s > 0 else float("inf")
            self._start_listening(until, "", cmd.reason or "listen command")
        else:
            self._stop_listening(cmd.reason or "listen command")

    # -- clicks from any client ----------------------------------------------------------------
    def _answer(self, click_id: str, reason: str | None) -> None:
        self.pub_status.put(ClickStatus(header=self.header(), id=click_id, accepted=reason is None, reason=reason or ""))
        if reason is not None:
            self.rejected += 1
            self.last_reason = reason
            self.log.warning("click %s rejected: %s", click_id, reason)

    def _accept(self, click: Click) -> None:
        """Validate and publish a click (from a client or the laser); always answer its status."""
        reason = validate_click(click.point_m, click.header.frame, self.algo.click)
        if reason is not None:
            self._answer(click.id, reason)
            return
        decision = approach_decision(np.asarray(click.point_m, float), self.algo.approach)
        out = click.model_copy(update={
            "header": Header(stamp_s=click.header.stamp_s or self.now(), frame="base"),
            "second_click_needed": bool(decision.second_click_needed),
            "request_id": click.request_id or self.request_id,
        })
        self.pub_click.put(out)
        self.published += 1
        self._answer(click.id, None)
        self.log.info("click %s from %s at (%.3f, %.3f, %.3f) m%s", click.id, click.source, *click.point_m,
                      " (far: second click needed)" if out.second_click_needed else "")

    def _on_client_click(self, click: Click) -> None:
        self._accept(click)

    # -- pixel clicks: the touch-screen interface (001 sec 4.1, Choi et al 2008) ------------------
    async def _on_pixel_click(self, pc: PixelClick) -> None:
        """A camera pixel -> its ray in base -> a perception scan around the ray's azimuth -> the
        nearest range return along the ray (`geometry.pixel_click_to_point`) -> a click."""
        cfg: InterfaceServiceConfig = self.config
        if not self.scan_client.server_alive:
            self._answer(pc.id, "pixel clicks need a range scan, and the perception service is not running")
            return
        try:
            key = self.keys.camera_image(pc.camera)
        except ValueError as exc:
            self._answer(pc.id, str(exc))
            return
        cam = self.bus.subscribe(key, Image, Latest())
        try:
            img = await self.clock.wait_for(cam.get(), cfg.stereo_timeout_s, f"an image from {pc.camera}")
        except asyncio.TimeoutError:
            self._answer(pc.id, f"no image from camera {pc.camera!r}: is it a camera of this robot?")
            return
        finally:
            cam.close()
        k = _intrinsics(img)
        if not (0 <= pc.u < img.width and 0 <= pc.v < img.height):
            self._answer(pc.id, f"pixel ({pc.u:.0f}, {pc.v:.0f}) is outside the {img.width}x{img.height} image of {pc.camera}")
            return
        origin, d = pixel_rays(np.array([pc.u, pc.v]), k, img.T_camera_in_base)
        azimuth = float(np.clip(math.atan2(d[0, 1], d[0, 0]), -2.3, 2.3))
        self.log.info("pixel click %s on %s (%.0f, %.0f): scanning around azimuth %.1f deg", pc.id, pc.camera, pc.u, pc.v,
                      math.degrees(azimuth))
        res = await self.scan_client.run(ScanGoal(preset=cfg.pixel_scan_preset, azimuth_rad=azimuth,
                                                    carriage_height_m=cfg.pixel_scan_carriage_height_m), timeout_s=cfg.pixel_scan_timeout_s)
        if res.state != "succeeded" or res.result is None:
            self._answer(pc.id, f"the range scan for the pixel click failed: {res.reason}")
            return
        hit = pixel_click_to_point(pc.u, pc.v, k, img.T_camera_in_base, np.asarray(res.result.cloud.points_m), self.algo.click)
        if hit is None:
            self._answer(pc.id, "no range return along that pixel's ray (too far, or nothing the laser sees)")
            return
        self._accept(Click(header=Header(stamp_s=img.header.stamp_s, frame="base"), id=pc.id, point_m=_vec(hit.point_base),
                           source="pixel", uncertainty_m=float(hit.range_m * self.algo.click.pixel_cone_rad)))

    # -- the laser pointer (002 sec 4.1) ---------------------------------------------------------
    def _listening(self) -> bool:
        if self.listen_until is None:
            return False
        if self.now() > self.listen_until:
            self._stop_listening("the click request timed out")
            return False
        return True

    def _base_moving(self) -> bool:
        o = self.odom.latest
        return o is not None and (abs(o.linear_mps) > 0.01 or abs(o.angular_radps) > 0.02)

    async def _laser_loop(self) -> None:
        """The laser pointer's loop; one failed step (a frame that does not decode, a bad pose) is
        counted and logged, never the end of the loop (issue 14)."""
        while True:
            try:
                await self._laser_step()
            except Exception as exc:  # CancelledError passes
                self.count_error("laser pointer step", exc)
                self._reset_detectors()
                await asyncio.sleep(0.05)  # wall: no hot loop on a repeating failure

    async def _laser_step(self) -> None:
        cfg: InterfaceServiceConfig = self.config
        if not self._listening():
            self._set_mode("idle")
            self._wake.clear()
            try:
                await within(self._wake.wait(), 1.0)
            except asyncio.TimeoutError:
                pass
            return
        self._set_mode("watching")
        frames: dict[str, Image] = {}
        got = asyncio.Event()

        def store(name: str):
            def cb(img: Image) -> None:
                frames[name] = img  # the newest of each view
                got.set()
            return cb

        subs = [self.bus.subscribe(self.keys.camera_image(n), Image, Latest(), store(n)) for n in cfg.omni_cameras]
        try:
            camera, detection, img = await self._watch(frames, got)
        finally:
            for sub in subs:
                sub.close()  # no subscriber: the sim stops rendering the omni views
        if detection is None:
            return
        click = await self._triangulate(detection, img, camera)
        if click is not None:
            self._accept(click)
            if self.listen_until != float("inf"):
                self._stop_listening("click received")
        self._reset_detectors()

    def _reset_detectors(self) -> None:
        for d in self.detectors.values():
            d.reset()

    async def _watch(self, frames: dict[str, Image], got: asyncio.Event) -> tuple[str, object | None, Image | None]:
        """Feed each omni view's frames to its spot detector until one confirms a spot (or we stop):
        (the view, the detection, its frame)."""
        while self._listening():
            if not frames:
                got.clear()
                try:
                    await self.clock.wait_for(got.wait(), 2.0, "an omni image")
                except asyncio.TimeoutError:
                    self.log.warning("no omni image for 2 s (is the sim running?)")
                continue
            name, img = frames.popitem()
            if self._base_moving():
                self._reset_detectors()  # the background model is only valid while the robot stands
                continue
            try:
                rgb = img.to_array()
            except ValueError as exc:  # a compressed frame that does not decode: dropped, counted
                self.count_error("omni frame", exc)
                continue
            # on the loop, not in a thread: reset() is called from the loop (a new request, the base
            # moving) and must never run in the middle of an update (~3 ms a frame)
            det = self.detectors[name].update(rgb, img.header.stamp_s)
            self.frames_watched += 1
            self.last_frame_stamp_s = max(self.last_frame_stamp_s, img.header.stamp_s)
            if det is not None and det.new:
                return name, det, img
        return "", None, None

    async def _head_lease_id(self) -> str:
        """The pan/tilt lease, acquired on first use and kept (re-acquired if it lapsed, e.g.
        after a sim restart); "" while another service holds the head (degraded, with why)."""
        self.head_lease = await self.keep_lease(self.head_lease, ["pantilt"])
        return self.head_lease.id("pantilt") if self.head_lease is not None else ""

    async def _aim_head(self, pan: float, tilt: float) -> bool:
        cfg: InterfaceServiceConfig = self.config
        lease_id = await self._head_lease_id()
        if not lease_id:
            return False
        self.pub_pantilt.put(PanTiltCmd(header=self.header(), pan_rad=pan, tilt_rad=tilt, lease_id=lease_id))
        try:
            await self.pantilt.wait_for(
                lambda s: abs(s.pan_rad - pan) < cfg.head_tolerance_rad and abs(s.tilt_rad - tilt) < cfg.head_tolerance_rad and not s.moving,
                cfg.head_settle_timeout_s)
            return True
        except asyncio.TimeoutError:
            self.log.warning("the stereo head did not reach pan %.3f tilt %.3f rad", pan, tilt)
            return False

    async def _stereo_pair(self, after_s: float, timeout_s: float) -> tuple[Image, Image] | None:
        """Left and right images rendered at the same sim time, no older than ``after_s``."""
        pairs = await self._stereo_pairs(after_s, 1, timeout_s)
        return pairs[0] if pairs else None

    async def _stereo_pairs(self, after_s: float, n: int, timeout_s: float) -> list[tuple[Image, Image]]:
        """``n`` successive synchronised pairs (left and right rendered at the same sim time), the
        first no older than ``after_s``; fewer if one does not come within ``timeout_s`` (robot time:
        the sim renders at its camera rate in sim time, however slowly the wall goes by).

        The hand jitters the spot, so only a pair of one instant can be triangulated. Subscribing
        here (and closing on return) is what makes the sim render the stereo cameras at all.
        """
        cfg: InterfaceServiceConfig = self.config
        lefts: dict[float, Image] = {}
        rights: dict[float, Image] = {}
        got = asyncio.Event()
        out: list[tuple[Image, Image]] = []

        def store(into: dict[float, Image]):
            def cb(img: Image) -> None:
                if img.header.stamp_s >= after_s:
                    into[img.header.stamp_s] = img
                    got.set()
            return cb

        subs = [self.bus.subscribe(self.keys.camera_image(cfg.stereo_cameras[0]), Image, Fifo(16), store(lefts)),
                self.bus.subscribe(self.keys.camera_image(cfg.stereo_cameras[1]), Image, Fifo(16), store(rights))]
        try:
            t_end = self.now() + timeout_s
            last = -math.inf
            while len(out) < n:
                common = sorted(t for t in set(lefts) & set(rights) if t > last)
                if common:
                    t = common[-1] if n == 1 else common[0]
                    out.append((lefts[t], rights[t]))
                    last = t
                    t_end = self.now() + timeout_s
                    continue
                remaining = t_end - self.now()
                if remaining <= 0:
                    break
                got.clear()
                try:
                    await self.clock.wait_for(got.wait(), remaining, "a stereo pair")
                except asyncio.TimeoutError:
                    break
            return out
        finally:
            for sub in subs:
                sub.close()

    async def _dwell(self, n: int) -> list[StereoView]:
        """``n`` successive synchronised stereo pairs with the head still (the dwell)."""
        cfg: InterfaceServiceConfig = self.config
        pairs = await self._stereo_pairs(self.now(), n, cfg.stereo_timeout_s)
        if len(pairs) < n:
            self.log.warning("%d of %d synchronised stereo pairs within %.1f s each", len(pairs), n, cfg.stereo_timeout_s)
        return [StereoView(li.to_array(), ri.to_array(), _intrinsics(li), li.T_camera_in_base, _intrinsics(ri),
                           ri.T_camera_in_base, li.header.stamp_s) for li, ri in pairs]

    async def _triangulate(self, det, omni: Image, camera: str) -> Click | None:
        cfg: InterfaceServiceConfig = self.config
        h = self.robot.head
        k_omni = _intrinsics(omni)
        look = plan_look(det.u_px, det.v_px, k_omni, omni.T_camera_in_base, pair_centre(self.robot.stereo_in_base),
                         self.algo.stereo, pan_limits_rad=(h.pan_min_rad, h.pan_max_rad),
                         tilt_limits_rad=(h.tilt_min_rad, h.tilt_max_rad))
        self.pub_spot.put(SpotObservation(header=self.header(), camera=camera, u_px=det.u_px, v_px=det.v_px,
                                          area_px=det.area_px, confidence=det.confidence,
                                          ray_origin_m=_vec(look.ray_origin_base), ray_direction=_vec(look.ray_direction_base)))
        self.log.info("spot at %s pixel (%.1f, %.1f): turning the stereo pair to pan %.3f tilt %.3f rad",
                      camera, det.u_px, det.v_px, look.head.pan_rad, look.head.tilt_rad)
        async with self._head_lock:
            self._set_mode("aiming")
            if not await self._aim_head(look.head.pan_rad, look.head.tilt_rad):
                self.last_reason = "the stereo head could not point at the spot"
                return None
            self._set_mode("triangulating")
            for attempt in range(cfg.stereo_attempts):
                views = await self._dwell(self.algo.stereo.dwell_pairs)
                if not views:
                    continue
                found = await asyncio.to_thread(locate_spot_dwell, views, self.algo.spot, self.algo.stereo,
                                                (look.ray_origin_base, look.ray_direction_base))
                if found is None:
                    continue
                self.log.info("spot held in %d of %d stereo pairs: click at the dwell's median", found.n_found, len(views))
                return Click(header=Header(stamp_s=found.stamp_s, frame="base"), point_m=_vec(found.point_base),
                             source="laser", uncertainty_m=float(found.uncertainty_m), request_id=self.request_id)
        self.last_reason = "the spot was seen by the omni camera but not found in both stereo images"
        self.log.warning("%s", self.last_reason)
        return None

    # -- faces (002 sec 4.5, 003 sec IV-B) --------------------------------------------------------
    async def _face_near(self, req: FaceNearRequest) -> FaceNearReply:
        cfg: InterfaceServiceConfig = self.config
        radius = req.radius_m or self.algo.face.radius_t_f_m
        point = np.asarray(req.point_m, float)
        found_faces = []
        async with self._head_lock:
            previous = self.mode
            self._set_mode("looking_for_faces")
            try:
                one_sided = []
                for z in cfg.face_search_heights_m:
                    found_faces, again = await self._faces_looking_at(np.array([point[0], point[1], z]))
                    if found_faces:
                        break
                    if again is not None:
                        one_sided.append(again)
                # nothing matched at any height: a face at one image's edge (a person close by) is looked
                # at again with the pair turned toward it. Only then: the cascade also fires on floor tiles
                # now and then, and a turn toward one of those must not pre-empt a face the next height sees
                if not found_faces:
                    for again in one_sided:
                        self.log.info("a face in one stereo image only: turning the pair toward it")
                        found_faces, _ = await self._faces_looking_at(again)
                        if found_faces:
                            break
            finally:
                self._set_mode(previous if previous != "looking_for_faces" else "idle")
        obs = [FaceObservation(position_m=_vec(f.position_base), uncertainty_m=float(f.uncertainty_m),
                               box_left_px=(f.left.x_px, f.left.y_px, f.left.w_px, f.left.h_px),
                               box_right_px=(f.right.x_px, f.right.y_px, f.right.w_px, f.right.h_px)) for f in found_faces]
        self.pub_faces.put(Faces(header=self.header("base"), faces=obs))
        near = face_near(point, found_faces, radius)
        for f in found_faces:
            self.log.info("face at (%.2f, %.2f, %.2f) m in base (+-%.2f m), %.2f m from the point", *f.position_base,
                          f.uncertainty_m, float(np.hypot(*(f.position_base[:2] - point[:2]))))
        if near is None:
            why = "no face found" if not found_faces else f"no face within {radius:.2f} m of the point"
            return FaceNearReply(found=False, faces=obs, reason=why)
        return FaceNearReply(found=True, face_m=_vec(near.face.position_base), horizontal_distance_m=float(near.horizontal_distance_m),
                             faces=obs, reason="")

    async def _faces_looking_at(self, target_base: np.ndarray) -> tuple[list, np.ndarray | None]:
        """Turn the stereo pair's centre toward ``target_base``, take a pair, find the faces in it:
        (faces triangulated in base, where to look again when a face was in one image only)."""
        cfg: InterfaceServiceConfig = self.config
        h = self.robot.head
        sol = aim_pan_tilt(target_base, pair_centre(self.robot.stereo_in_base), self.algo.stereo,
                           (h.pan_min_rad, h.pan_max_rad), (h.tilt_min_rad, h.tilt_max_rad))
        if not await self._aim_head(sol.pan_rad, sol.tilt_rad):
            return [], None
        pair = await self._stereo_pair(self.now(), cfg.stereo_timeout_s)
        if pair is None:
            return [], None
        li, ri = pair
        boxes_l = await asyncio.to_thread(self.faces.detect, li.to_array())
        boxes_r = await asyncio.to_thread(self.faces.detect, ri.to_array())
        kl, kr = _intrinsics(li), _intrinsics(ri)
        found = faces_3d(boxes_l, boxes_r, kl, li.T_camera_in_base, kr, ri.T_camera_in_base, self.algo.face,
                         self.algo.stereo)
        again = None if found else one_sided_face_aim(boxes_l, boxes_r, kl, li.T_camera_in_base, kr,
                                                      ri.T_camera_in_base, self.algo.face)
        return found, again

    async def teardown(self) -> None:
        self._end_request("the interface is stopping")
        self.listen_until = None
        if self.head_lease is not None:
            await self.head_lease.release()
        await self.scan_client.close()
