"""The interface service alone on a loopback bus: clicks from clients validated and answered,
bad clicks rejected with a reason, no camera subscribed while idle, bad payloads counted."""

from __future__ import annotations

import asyncio

import numpy as np

from schemas.click import Click, ClickStatus
from schemas.common import Header, Heartbeat
from schemas.hw import Image
from schemas.interface import InterfaceState, ListenCmd
from services.common.bus import Fifo, Latest
from tests.harness import ServiceUnderTest, bad_payload_sweep, heartbeat
from schemas.codec import encode
from schemas.click import ClickRequest
from schemas.hw import CameraIntrinsics


async def click_and_status(bus, click: Click, statuses, timeout: float = 5.0) -> ClickStatus:
    bus.publish(bus.keys.click_in, click)
    return await statuses.wait_for(lambda s: s.id == click.id, timeout)


async def test_client_clicks_validated(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace):
        statuses = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(32))
        clicks = bus.subscribe(bus.keys.click, Click, Fifo(32))
        good = Click(point_m=(1.5, 0.1, 0.72), source="test")
        st = await click_and_status(bus, good, statuses)
        assert st.accepted and st.reason == ""
        out = await clicks.get(timeout=3)
        assert out.id == good.id and out.point_m == good.point_m and out.header.frame == "base"
        assert out.second_click_needed, "1.5 m is beyond the 1.0 m two-step distance (002 sec 4.2)"
        near = Click(point_m=(0.8, 0.0, 0.0), source="test")
        assert (await click_and_status(bus, near, statuses)).accepted
        assert not (await clicks.get(timeout=3)).second_click_needed
        cases = {
            "beyond": Click(point_m=(30.0, 0.0, 0.5)),
            "on the robot": Click(point_m=(0.05, 0.0, 0.5)),
            "height": Click(point_m=(1.0, 0.0, 7.0)),
            "frame": Click(header=Header(frame="map"), point_m=(1.0, 0.0, 0.5)),
        }
        for words, click in cases.items():
            st = await click_and_status(bus, click, statuses)
            assert not st.accepted and words in st.reason, (words, st.reason)
        assert clicks.get_nowait() is None, "a rejected click must not be republished"


async def test_idle_interface_requests_no_camera(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace):
        omni = bus.publisher(bus.keys.camera_image("omni"), Image)
        state = bus.subscribe(bus.keys.interface_state, InterfaceState, Latest())
        st = await state.get(timeout=5)
        assert st.mode == "idle" and not st.listening
        # a later state (1 Hz) proves the service's loop has run since: still idle, still no camera
        later = await state.wait_for(lambda s: s.header.stamp_s > st.header.stamp_s, 5)
        assert later.mode == "idle" and later.omni_frames_watched == 0
        assert not omni.matching, "an idle interface must not subscribe to cameras"
        bus.publish(bus.keys.interface_listen, ListenCmd(on=True, reason="test"))
        await state.wait_for(lambda s: s.listening and s.mode == "watching", 5)

        async def matched() -> None:
            while not omni.matching:
                await asyncio.sleep(0.05)

        await asyncio.wait_for(matched(), 5)
        bus.publish(bus.keys.interface_listen, ListenCmd(on=False))
        await state.wait_for(lambda s: not s.listening and s.mode == "idle", 5)

        async def unmatched() -> None:
            while omni.matching:
                await asyncio.sleep(0.05)

        await asyncio.wait_for(unmatched(), 5)


async def test_bad_payloads(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace) as svc:
        k = bus.keys
        report = await bad_payload_sweep(bus, svc, [k.click_in, k.pixel_click, k.click_request, k.interface_listen,
                                                    k.pantilt_state, k.base_odom])
        assert report["decode_errors"] >= report["sent"]
        statuses = bus.subscribe(k.click_status, ClickStatus, Fifo(8))
        assert (await click_and_status(bus, Click(point_m=(1.0, 0.0, 0.0)), statuses)).accepted
        hb = await heartbeat(bus, "interface")
        assert hb.errors == 0


async def test_pixel_click_without_perception_is_refused_with_a_reason(router, namespace):
    from schemas.click import PixelClick

    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace):
        statuses = bus.subscribe(bus.keys.click_status, ClickStatus, Fifo(8))
        pc = PixelClick(camera="omni", u=320, v=240)
        bus.publish(bus.keys.pixel_click, pc)
        st = await statuses.wait_for(lambda s: s.id == pc.id, 10)
        assert not st.accepted and "perception" in st.reason


def _omni(encoding: str = "rgb8", data: bytes | None = None, T=None) -> Image:
    w, h = 8, 6
    return Image.model_construct(
        header=Header(stamp_s=0.0, frame="omni_optical"), camera="omni", width=w, height=h, encoding=encoding,
        data=bytes(w * h * 3) if data is None else data, intrinsics=CameraIntrinsics(fx=5.0, fy=5.0, cx=4.0, cy=3.0),
        T_camera_in_base=np.eye(4) if T is None else T)


async def test_bad_frames_poses_and_log_forgery_never_kill_the_interface(router, namespace):
    """issue 14: a schema-valid jpeg that does not decode on hw/cam/omni/image killed the
    interface's laser task (exit 1, then failed for good); a NaN / zero / 1e300 T_camera_in_base
    raised LinAlgError; a newline in a click id forged a log line. Now: the frames are dropped and
    counted (the heartbeat's errors and last_error), the poses refused where decoded, the id refused."""
    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace) as svc:
        k = bus.keys
        state = bus.subscribe(k.interface_state, InterfaceState, Latest())
        bus.publish(k.interface_listen, ListenCmd(on=True, reason="test"))
        await state.wait_for(lambda s: s.listening and s.mode == "watching", 5)
        omni = bus.publisher(k.camera_image("omni"), Image)
        deadline = asyncio.get_running_loop().time() + 5
        while not omni.matching and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.05)
        hb0 = await heartbeat(bus, "interface")
        for _ in range(5):  # each would have been a crash (5 restarts: failed for good)
            omni.put_bytes(encode(_omni("jpeg", b"\xff\xd8\xff" + b"x" * 40)))
            await asyncio.sleep(0.05)
        for T in (np.full((4, 4), np.nan), np.zeros((4, 4)), np.full((4, 4), 1e300)):
            omni.put_bytes(encode(_omni(T=T)))
        omni.put_bytes(encode(_omni("jpeg", b"x")))  # the exact payload: no jpeg signature
        forged = "abc\n00:00:00.000 ERROR   elle.interface: FORGED LINE"
        bus.publish_bytes(k.click_in, encode(Click.model_construct(header=Header(frame="base"), id=forged, point_m=(1.0, 0.0, 0.5),
                                                                  source="test", uncertainty_m=0.0, request_id="",
                                                                  second_click_needed=False)))
        bus.publish_bytes(k.click_request, encode(ClickRequest.model_construct(header=Header(), id="r1", reason=forged,
                                                                               previous_click_id="", timeout_s=5.0)))
        hb = await heartbeat(bus, "interface", timeout=5, newer_than=hb0.uptime_s)
        t_end = asyncio.get_running_loop().time() + 5
        while (hb.errors < hb0.errors + 5 or hb.decode_errors < hb0.decode_errors + 6) and asyncio.get_running_loop().time() < t_end:
            hb = await heartbeat(bus, "interface", timeout=5, newer_than=hb.uptime_s)
        assert hb.errors >= hb0.errors + 5, hb
        assert "cannot decode jpeg" in hb.last_error, hb.last_error
        assert hb.decode_errors >= hb0.decode_errors + 6, hb
        assert svc.alive, "the interface died on a bad frame"
        st = await state.wait_for(lambda s: s.header.stamp_s > hb.header.stamp_s, 5)
        assert st.listening and st.mode == "watching", "the laser loop stopped"
        statuses = bus.subscribe(k.click_status, ClickStatus, Fifo(8))
        assert (await click_and_status(bus, Click(point_m=(1.0, 0.0, 0.0)), statuses)).accepted
    assert not any(line.startswith("00:00:00.000") for line in svc.output.splitlines()), "a wire value forged a log line"


async def test_click_requests_always_get_an_answer(router, namespace, tmp_path):
    """A request that times out is answered (a ClickStatus with its id, why); one that a killed
    interface was serving is reported lost by the restarted interface (issue 14: lost silently)."""
    async with router.bus(namespace) as bus:
        k = bus.keys
        statuses = bus.subscribe(k.click_status, ClickStatus, Fifo(16))
        state = bus.subscribe(k.interface_state, InterfaceState, Latest())
        for life in ("first", "restarted"):
            svc = ServiceUnderTest("interface", router, namespace, config={"state_dir": str(tmp_path)},
                                   expect_clean_exit=life == "restarted")
            async with svc:
                if life == "first":
                    quick = ClickRequest(reason="point, quickly", timeout_s=0.5)
                    bus.publish(k.click_request, quick)
                    st = await statuses.wait_for(lambda s: s.id == quick.id, 10)
                    assert not st.accepted and "timed out" in st.reason, st
                    req = ClickRequest(reason="point at the cup", timeout_s=600)
                    bus.publish(k.click_request, req)
                    await state.wait_for(lambda s: s.request_id == req.id, 5)
                    svc.proc.kill()  # kill -9 while serving it
                    svc.proc.wait(5)
                    continue
                st = await statuses.wait_for(lambda s: s.id == req.id, 10)
                assert not st.accepted and "lost" in st.reason, st


async def test_a_click_flood_loses_no_status_uncounted(router, namespace):
    """issue 14: at ~3,300 clicks/s 0.8-6 % of the statuses never arrived and `dropped` said 0
    (an unbounded asyncio queue behind the callback, transport drops invisible). Now the inbox is
    the real `Fifo(64)` bound: every click sent is either answered or counted in the interface's
    heartbeat `dropped`, exactly; the statuses are put with BLOCK, so none is lost on the way."""
    n = 2000
    async with router.bus(namespace) as bus, ServiceUnderTest("interface", router, namespace):
        k = bus.keys
        answered: set[str] = set()
        bus.subscribe(k.click_status, ClickStatus, Fifo(100_000), lambda s: answered.add(s.id))
        hbs = bus.subscribe(k.heartbeat("interface"), Heartbeat, Latest())
        probe = Click(point_m=(1.0, 0.0, 0.5), source="test")  # matched both ways before the flood
        bus.publish(k.click_in, probe)
        t_end = asyncio.get_running_loop().time() + 10
        while probe.id not in answered:
            assert asyncio.get_running_loop().time() < t_end, "no status for the probe click"
            await asyncio.sleep(0.02)
        before = await hbs.get(timeout=5)
        sent = []
        for i in range(n):  # as fast as the client can put them: far beyond what the interface takes
            c = Click(point_m=(1.0, 0.0, 0.5), source="test")
            sent.append(c.id)
            bus.publish(k.click_in, c)
            if i % 250 == 0:
                await asyncio.sleep(0)

        def settled(hb: Heartbeat) -> bool:
            return sum(i in answered for i in sent) + hb.dropped - before.dropped >= n

        hb = await hbs.wait_for(settled, 30)
        await asyncio.sleep(0.5)  # statuses still on their way would show up as over-counted below
        got = sum(i in answered for i in sent)
        dropped = hb.dropped - before.dropped
        assert got + dropped == n, f"{n} clicks: {got} answered + {dropped} counted as dropped"
        assert dropped > 0, "a flood several times faster than the interface takes clicks overflows its Fifo(64): the bound is real"
        assert bus.counters.dropped == 0, "the client's own inbox dropped statuses"
