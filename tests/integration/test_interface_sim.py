"""The interface on the simulated robot: laser clicks triangulated against the sim's truth, no
click without the laser, faces found on the seated person and not on the empty chair."""

from __future__ import annotations

import asyncio
import contextlib
import math

import numpy as np
import pytest

from schemas.click import Click
from schemas.common import Ack
from schemas.interface import FaceNearReply, FaceNearRequest, InterfaceState, ListenCmd, SpotObservation
from schemas.sim import Clock, LaserPointerCmd, ResetRequest, Truth
from services.common.bus import Fifo, Latest
from tests.harness import ServiceUnderTest

SIM_ENV = dict(env={"MUJOCO_GL": "egl"}, start_timeout_s=60)


@contextlib.asynccontextmanager
async def stack(router, namespace, scenario: str, speed="max", interface: dict | None = None):
    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": speed, "scenario": scenario}, **SIM_ENV), \
            ServiceUnderTest("interface", router, namespace, config=interface):
        yield bus


async def laser_click(bus, target_world, timeout: float = 60.0) -> tuple[Click, np.ndarray]:
    """Shine the simulated laser at a world point; return the click and the true spot in base."""
    clicks = bus.subscribe(bus.keys.click, Click, Fifo(8))
    truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Fifo(64))
    try:
        bus.publish(bus.keys.interface_listen, ListenCmd(on=True, timeout_s=0.0, reason="test"))
        bus.publish(bus.keys.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=tuple(target_world)))
        click = await clicks.get(timeout=timeout)
        # the truth of the spot at the instant of the stereo pair the click was made from
        history = []
        while (t := truth.get_nowait()) is not None:
            history.append(t)
        if not history:
            history.append(await truth.get(timeout=5))
        best = min(history, key=lambda t: abs(t.header.stamp_s - click.header.stamp_s))
        assert best.laser_spot_world_m is not None
        return click, best.world_to_base(best.laser_spot_world_m)
    finally:
        bus.publish(bus.keys.sim_laser_pointer, LaserPointerCmd(on=False))
        bus.publish(bus.keys.interface_listen, ListenCmd(on=False))
        clicks.close()
        truth.close()


async def test_laser_click_on_the_phone_table_and_floor(router, namespace):
    errors = []
    async with stack(router, namespace, "phone_on_table", speed=1.0) as bus:
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        world = await truth.get(timeout=20)
        phone = next(o for o in world.objects if o.category == "cellphone")
        # floor points the stereo head sees past the table (farther ones hide behind its top)
        targets = [phone.pose.position_m, (1.3, 0.4, 0.0), (1.0, -0.5, 0.0)]
        for target in targets:
            click, spot_base = await laser_click(bus, target)
            err = float(np.linalg.norm(np.asarray(click.point_m) - spot_base))
            errors.append(err)
            assert click.source == "laser" and click.header.frame == "base"
            assert err < 0.05, f"laser click {click.point_m} vs true spot {spot_base}: {err * 100:.1f} cm"
    assert float(np.median(errors)) <= 0.03, f"p50 error {np.median(errors) * 100:.1f} cm (target 3 cm)"


async def test_a_spot_beside_the_robot_is_seen_by_a_side_view(router, namespace):
    """002 sec 4.1: the omni camera sees 240 deg in azimuth. A floor spot 104 deg to the robot's
    left, outside the 115 deg front view (eval.visibility's projection: u -31 px, v 624 px in the
    front image, (216, 303) px in the left one), is found by the left view and triangulated like
    any other (with the front view alone it was never seen).

    Not 90 deg: (0, 1.2, 0) projects 5 px below the front image's bottom edge, and the spot's disc
    with the cameras' extrinsic error brought it into the front view's corner in one CI run (the
    front view then made the click, and the left view never reported)."""
    async with stack(router, namespace, "phone_on_table") as bus:
        spots = bus.subscribe(bus.keys.interface_spot, SpotObservation, Fifo(8))
        await bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest()).get(timeout=20)
        click, spot_base = await laser_click(bus, (-0.3, 1.2, 0.0))
        err = float(np.linalg.norm(np.asarray(click.point_m) - spot_base))
        assert err < 0.05, f"laser click {click.point_m} vs true spot {spot_base}: {err * 100:.1f} cm"
        # the left view reported it. Not necessarily first: in one of seven runs here the front view
        # first reported a detection on its bottom row (u 308 px, v 479 px), the stereo pair found no
        # spot there, and the left view's report then made the click
        cams = []
        while "omni_left" not in cams:
            cams.append((await spots.get(timeout=5)).camera)
            assert len(cams) < 8, f"the left view never reported the spot: {cams}"


# 60 s of robot time with the three omni views rendered in lockstep: 70 s wall alone on this machine,
# past the default 120 s bound beside another worker (fresh clone at 7b2848f) and past its own 240 s
# wait for the frames (fresh clone at ea77b7d); so the front view only, a third of the renders
@pytest.mark.timeout(300)
async def test_no_click_in_60_s_without_the_laser_nor_from_a_green_object(router, namespace):
    """60 s of sim time listening, no laser, a laser-green toy block in the omni view: no click.
    Then the laser on the phone still gives one (the block does not confuse the detector). The
    front omni view only: the block and the phone are in front of the robot."""
    async with stack(router, namespace, "green_distractor", interface={"omni_cameras": ["omni"]}) as bus:
        clicks = bus.subscribe(bus.keys.click, Click, Fifo(8))
        clock = bus.subscribe(bus.keys.sim_clock, Clock, Latest())
        state = bus.subscribe(bus.keys.interface_state, InterfaceState, Latest())
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        world = await truth.get(timeout=20)
        assert any(o.category == "green_toy_block" for o in world.objects)
        t0 = (await clock.get(timeout=20)).sim_time_s
        frames0 = (await state.get(timeout=10)).omni_frames_watched
        bus.publish(bus.keys.interface_listen, ListenCmd(on=True, reason="test"))
        # first prove the detector looked: omni frames fed to it up to 60 s of robot time later
        st = await state.wait_for(lambda s: s.last_omni_stamp_s >= t0 + 60.0, 240)
        watched = st.omni_frames_watched - frames0
        assert watched >= 60, f"only {watched} omni frames watched in 60 s of robot time"
        assert st.listening and st.clicks_published == 0 and clicks.get_nowait() is None, \
            f"a click appeared with no laser pointer on ({watched} frames watched)"
        phone = next(o for o in world.objects if o.category == "cellphone")
        click, spot_base = await laser_click(bus, phone.pose.position_m)
        assert np.linalg.norm(np.asarray(click.point_m) - spot_base) < 0.05


@pytest.mark.parametrize("scenario,person", [("person_and_wall", True), ("empty_chair", False)])
async def test_face_near_the_chair(router, namespace, scenario, person):
    async with stack(router, namespace, scenario) as bus:
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await truth.get(timeout=20)
        chair_base = (2.2, 0.0, 0.45)  # both scenarios put the chair 2.2 m ahead of the robot
        reply = await bus.query(bus.keys.query("interface", "face_near"), FaceNearRequest(point_m=chair_base), FaceNearReply, timeout=60)
        if person:
            assert reply.found, reply.reason
            assert reply.horizontal_distance_m < 0.5
            assert 0.9 < reply.face_m[2] < 1.6, f"a seated person's face height, got {reply.face_m}"
        else:
            assert not reply.found and not reply.faces, reply


async def test_face_near_the_feet_of_a_person_close_by(router, namespace):
    """The seated user 1.3 m away clicks the floor at their feet (`elle demo`'s delivery): looking
    above the click, the face is in the left image only; turned toward it, both images have it."""
    async with stack(router, namespace, "person_close_by") as bus:
        truth = bus.subscribe(bus.keys.sim_truth("state"), Truth, Latest())
        await truth.get(timeout=20)
        feet_base = (0.86, 0.03, 0.0)
        reply = await bus.query(bus.keys.query("interface", "face_near"), FaceNearRequest(point_m=feet_base), FaceNearReply,
                                timeout=60)
        assert reply.found, reply.reason
        assert 0.9 < reply.face_m[2] < 1.6 and np.hypot(reply.face_m[0] - 1.25, reply.face_m[1] - 0.42) < 0.25, reply


async def test_pixel_clicks_land_on_the_right_surface(router, namespace):
    """A click on an omni pixel becomes the nearest range return along its ray (the touch-screen
    interface): a pixel on the table top gives a point at the table's height, a floor pixel one
    on the floor."""
    from schemas.click import ClickStatus, PixelClick
    from schemas.hw import Image
    from services.interface.geometry import CameraIntrinsics, project_points

    async with router.bus(namespace) as bus, \
            ServiceUnderTest("sim", router, namespace, config={"speed": "max"}, **SIM_ENV), \
            ServiceUnderTest("perception", router, namespace), \
            ServiceUnderTest("interface", router, namespace):
        statuses = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(8))
        clicks = bus.subscribe(bus.keys.click, Click, Fifo(8))
        omni = bus.subscribe(bus.keys.camera_image("omni"), Image, Latest())
        img = await omni.get(timeout=30)
        omni.close()
        k = CameraIntrinsics(img.intrinsics.fx, img.intrinsics.fy, img.intrinsics.cx, img.intrinsics.cy, img.width, img.height)
        for target, surface_z in (((1.7, -0.2, 0.715), 0.715), ((1.0, 0.5, 0.0), 0.0)):
            uv, _ = project_points(np.array(target), k, img.T_camera_in_base)
            pc = PixelClick(camera="omni", u=float(uv[0, 0]), v=float(uv[0, 1]))
            bus.publish(bus.keys.pixel_click, pc)
            st = await statuses.wait_for(lambda s: s.id == pc.id, 120)
            assert st.accepted, st.reason
            click = await clicks.get(timeout=5)
            assert click.source == "pixel" and click.id == pc.id
            assert abs(click.point_m[2] - surface_z) < 0.03, f"pixel on z={surface_z} landed at {click.point_m}"
            assert np.hypot(click.point_m[0] - target[0], click.point_m[1] - target[1]) < 0.08
