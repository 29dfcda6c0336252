"""Perception's hand_segment query alone on a loopback bus (002 sec 4.4.2): frames published on
hw/cam/hand/image (a dark bar on a light floor drawn through a camera 30 cm above it looking
down) are segmented and the ellipse comes back on the plane in base; without frames the reply says
so; a frame that is not a colour image is refused with a reason."""

from __future__ import annotations

import asyncio
import math

import cv2
import numpy as np
import pytest

from schemas.common import Header
from schemas.hw import CameraIntrinsics, Image
from schemas.perception import HandSegmentRequest
from schemas.specs import PERCEPTION_HAND_SEGMENT
from services.common.bus import QueryError
from tests.harness import ServiceUnderTest

FX, CX, CY = 53.4, 159.5, 119.5


def _camera() -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # optical z down, x = base x
    t[:3, 3] = (0.47, 0.02, 0.30)
    return t


def _frame(stamp: float, bar_xy=(0.49, 0.03), yaw_deg=-40.0, encoding="rgb8") -> Image:
    t = _camera()
    img = np.full((240, 320, 3), 205, np.uint8)
    a = math.radians(yaw_deg)
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    c = np.asarray(bar_xy)
    pts = []
    for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
        p = np.append(c + sx * 0.08 * u + sy * 0.02 * v, 0.0)
        pc = np.linalg.inv(t) @ np.append(p, 1.0)
        pts.append((FX * pc[0] / pc[2] + CX, FX * pc[1] / pc[2] + CY))
    cv2.fillConvexPoly(img, np.round(pts).astype(np.int32), (30, 25, 20))
    if encoding == "mono8":
        data = img[..., 0].tobytes()
    else:
        data = img.tobytes()
    return Image(header=Header(stamp_s=stamp, frame="base"), camera="hand", width=320, height=240, encoding=encoding,
                 data=data, intrinsics=CameraIntrinsics(fx=FX, fy=FX, cx=CX, cy=CY), T_camera_in_base=_camera())


async def test_hand_segment_finds_the_bar_on_the_plane(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("perception", router, namespace):
        pub = bus.publisher(bus.keys.camera_image("hand"), Image)
        # nobody publishing: a reply that says so (not a hang, not an error)
        none = await bus.ask(PERCEPTION_HAND_SEGMENT, HandSegmentRequest(plane_height_m=0.0, aperture_m=None), timeout=15)
        assert not none.found and "no hand camera frame" in none.reason

        stamp = 10.0
        stop = asyncio.Event()

        async def camera(encoding="rgb8"):
            nonlocal stamp
            while not stop.is_set():
                stamp += 0.1
                pub.put(_frame(stamp, encoding=encoding))
                await asyncio.sleep(0.05)

        task = asyncio.create_task(camera())
        try:
            rep = await bus.ask(PERCEPTION_HAND_SEGMENT, HandSegmentRequest(plane_height_m=0.0, after_s=10.25, aperture_m=None), timeout=15)
        finally:
            stop.set()
            await task
        assert rep.found, rep.reason
        assert rep.image_stamp_s >= 10.25
        assert rep.camera_height_m == pytest.approx(0.30)
        assert math.hypot(rep.center_m[0] - 0.49, rep.center_m[1] - 0.03) < 0.01
        assert rep.center_m[2] == pytest.approx(0.0)
        d = (math.degrees(rep.major_axis_yaw_rad) + 40.0 + 90.0) % 180.0 - 90.0
        assert abs(d) < 8.0
        assert 0.02 < rep.sigma_major_m < 0.08 and rep.sigma_minor_m < rep.sigma_major_m

        stop.clear()
        task = asyncio.create_task(camera("mono8"))
        try:
            with pytest.raises(QueryError, match="not a colour image"):
                await bus.ask(PERCEPTION_HAND_SEGMENT, HandSegmentRequest(plane_height_m=0.0, after_s=stamp, aperture_m=None), timeout=15)
        finally:
            stop.set()
            await task
