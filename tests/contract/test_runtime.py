"""The runtime over a real loopback Zenoh router: pub/sub, queries, actions (cancel, timeout,
server death), the clock following a published sim clock, bad payloads counted, clean stop."""

from __future__ import annotations

import asyncio
import os
import signal
import time

import pytest

from schemas.click import Click
from schemas.common import Empty
from schemas.sim import Clock
from services.common.actions import ActionClient
from services.common.bus import Bus, Fifo, Latest, QueryError, QueryTimeout
from services.common.clock import Clock as RobotClock
from tests.harness import ServiceUnderTest, bad_payload_sweep, heartbeat
from tests.helpers.echo_service import CountGoal, count_spec

ECHO = "tests.helpers.echo_service"


async def test_pubsub_fifo_and_latest(router, namespace):
    async with router.bus(namespace) as a, router.bus(namespace) as b:
        key = a.keys.service("t", "clicks")
        fifo = b.subscribe(key, Click, Fifo(100))
        latest = b.subscribe(key, Click, Latest())
        # publish until the first one arrives: the subscription has then reached the publisher
        probe = Click(point_m=(0, 0, 0), source="test")
        pub = a.publisher(key, Click)
        t_end = time.monotonic() + 5
        while fifo.get_nowait() is None:
            assert time.monotonic() < t_end, "subscription never matched"
            pub.put(probe)
            await asyncio.sleep(0.05)
        while fifo.get_nowait() is not None:
            pass
        for i in range(10):
            pub.put(Click(point_m=(float(i), 0, 0), source="test"))
        got = [await fifo.get(timeout=2) for _ in range(10)]
        assert [c.point_m[0] for c in got] == list(range(10))
        last = await latest.wait_for(lambda c: c.point_m[0] == 9.0, 2)
        assert last.point_m == (9.0, 0.0, 0.0)


async def test_a_put_while_the_bus_closes_is_dropped_and_counted_not_raised(router, namespace):
    # a liveliness callback that publishes while its service shuts down (the executive's stop
    # command, seen as "zenoh.ZError: Undeclared publisher" in a stack log) must not raise
    a = await Bus(router.options(namespace), name="test").open()
    pub = a.publisher(a.keys.service("t", "late"), Click)
    pub.put(Click(point_m=(0, 0, 0), source="test"))
    before = a.counters.msgs_out
    await a.close()
    pub.put(Click(point_m=(1, 0, 0), source="test"))
    assert a.counters.closed_out == 1 and a.counters.msgs_out == before
    # a one-off put (an action's result from a goal still ending at shutdown: CI at 85aa0c0)
    a.publish(a.keys.service("t", "late"), Click(point_m=(2, 0, 0), source="test"))
    assert a.counters.closed_out == 2 and a.counters.msgs_out == before


async def test_fifo_overflow_drops_oldest_and_counts(router, namespace):
    async with router.bus(namespace) as a, router.bus(namespace) as b:
        key = a.keys.service("t", "flood")
        sub = b.subscribe(key, Click, Fifo(5))
        pub = a.publisher(key, Click)
        t_end = time.monotonic() + 5
        while sub.received == 0 and not sub._queue:
            assert time.monotonic() < t_end
            pub.put(Click(point_m=(-1, 0, 0)))
            await asyncio.sleep(0.05)
        sub._queue.clear()
        for i in range(50):
            pub.put(Click(point_m=(float(i), 0, 0)))

        async def all_in() -> None:
            while sub.dropped < 45:
                await asyncio.sleep(0.01)

        await asyncio.wait_for(all_in(), 5)
        rest = [sub.get_nowait() for _ in range(5)]
        assert [c.point_m[0] for c in rest] == [45, 46, 47, 48, 49]
        assert b.counters.dropped >= 45


async def test_service_pubsub_query_and_clean_stop(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo") as svc:
        out = bus.subscribe(bus.keys.service("echo", "out"), Click, Fifo(10))
        click = Click(point_m=(1.0, 2.0, 0.7), source="test")

        async def echo_once() -> Click:
            while True:
                bus.publish(bus.keys.service("echo", "in"), click)
                try:
                    return await out.get(timeout=0.2)
                except asyncio.TimeoutError:
                    continue

        echoed = await asyncio.wait_for(echo_once(), 5)
        assert echoed.id == click.id and echoed.point_m == click.point_m
        stamp = await bus.query(bus.keys.query("echo", "stamp"), Empty(), Clock, timeout=2)
        assert abs(stamp.sim_time_s - time.time()) < 5  # no sim clock: wall time
        hb = await heartbeat(bus, "echo")
        assert hb.pid == svc.proc.pid and hb.msgs_in >= 1 and hb.msgs_out >= 1
    assert svc.stop_duration_s < 2.5


async def test_query_errors_are_readable(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo"):
        with pytest.raises(QueryTimeout, match="nothing answered|no reply"):
            await bus.query(bus.keys.query("echo", "nobody-here"), Empty(), Clock, timeout=0.5)
        # a request of the wrong schema is answered with the reason, not silence
        with pytest.raises(QueryError, match="extra|wrong schema"):
            await bus.query(bus.keys.query("echo", "stamp"), Click(point_m=(0, 0, 0)), Clock, timeout=2)


async def test_bad_payloads_counted_service_survives(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo") as svc:
        report = await bad_payload_sweep(bus, svc, [bus.keys.service("echo", "in")])
        assert report["decode_errors"] >= report["sent"]
        # and it still works
        out = bus.subscribe(bus.keys.service("echo", "out"), Click, Fifo(10))
        bus.publish(bus.keys.service("echo", "in"), Click(point_m=(3, 3, 3)))
        assert (await out.get(timeout=3)).point_m == (3.0, 3.0, 3.0)


async def test_action_feedback_result_failure(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo"):
        client = ActionClient(bus, count_spec("echo"))
        handle = await client.send(CountGoal(n=5, step_s=0.01), timeout_s=10)
        res = await asyncio.wait_for(handle.result(), 10)
        assert res.state == "succeeded" and res.result.total == 5
        fbs = []
        while not handle.feedback.empty():
            fbs.append(handle.feedback.get_nowait().i)
        assert fbs == [0, 1, 2, 3, 4]
        failed = await client.run(CountGoal(n=5, fail_at=2), timeout_s=10)
        assert failed.state == "failed" and "fail at 2" in failed.reason


async def test_action_cancel_busy_and_timeout(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo"):
        client = ActionClient(bus, count_spec("echo"))
        long = await client.send(CountGoal(n=1000, step_s=0.05), timeout_s=60)
        await asyncio.wait_for(long.feedback.get(), 5)
        busy = await client.send(CountGoal(n=1), timeout_s=5)
        rejected = await busy.result()
        assert rejected.state == "rejected" and "busy" in rejected.reason
        await long.cancel()
        res = await asyncio.wait_for(long.result(), 5)
        assert res.state == "canceled"
        timed = await client.run(CountGoal(n=1000, step_s=0.05), timeout_s=0.5)
        assert timed.state == "timed_out"


async def test_action_fails_at_once_when_server_dies(router, namespace):
    async with router.bus(namespace) as bus:
        async with ServiceUnderTest(ECHO, router, namespace, name="echo", expect_clean_exit=False) as svc:
            client = ActionClient(bus, count_spec("echo"))
            handle = await client.send(CountGoal(n=10_000, step_s=0.05), timeout_s=120)
            await asyncio.wait_for(handle.feedback.get(), 5)
            os.kill(svc.proc.pid, signal.SIGKILL)
            t0 = time.monotonic()
            res = await asyncio.wait_for(handle.result(), 10)
            assert res.state == "failed" and "died" in res.reason
            assert time.monotonic() - t0 < 5, "the client must not wait for the goal timeout"


async def test_service_clock_follows_published_sim_clock(router, namespace):
    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo"):
        pub = bus.publisher(bus.keys.sim_clock, Clock)

        async def stamped_at(t: float) -> float:
            while True:
                pub.put(Clock(sim_time_s=t))
                st = await bus.query(bus.keys.query("echo", "stamp"), Empty(), Clock, timeout=2)
                if st.sim_time_s == t:
                    return st.sim_time_s
                await asyncio.sleep(0.05)

        assert await asyncio.wait_for(stamped_at(42.5), 5) == 42.5
        # an action step of 1 s robot time completes when the sim clock advances, not on wall time
        client = ActionClient(bus, count_spec("echo"))
        handle = await client.send(CountGoal(n=1, step_s=1.0), timeout_s=30)
        await asyncio.wait_for(handle.feedback.get(), 5)
        await asyncio.sleep(0.3)  # wall time passes, robot time does not
        # the service's loop ran meanwhile (it answers) and its clock still reads 42.5: then the goal runs on
        assert (await bus.query(bus.keys.query("echo", "stamp"), Empty(), Clock, timeout=2)).sim_time_s == 42.5
        assert not handle.done(), "1 s of sim time has not passed: the goal must still run"
        for t in (42.9, 43.2, 43.6):
            pub.put(Clock(sim_time_s=t))
            await asyncio.sleep(0.02)
        res = await asyncio.wait_for(handle.result(), 5)
        assert res.state == "succeeded"


async def test_local_clock_wall_then_sim(router, namespace):
    async with router.bus(namespace) as bus, router.bus(namespace) as sim:
        clock = RobotClock(bus)
        assert not clock.following_sim and abs(clock.now() - time.time()) < 1
        pub = sim.publisher(sim.keys.sim_clock, Clock)
        sleeper = asyncio.ensure_future(clock.sleep(100.0))  # 100 s: only the sim can make this quick
        t = 0.0
        while not sleeper.done():
            t += 5.0
            pub.put(Clock(sim_time_s=t, real_time_factor=50))
            await asyncio.sleep(0.01)
            assert t < 10_000
        assert clock.following_sim and clock.now() >= 100.0 and clock.real_time_factor == 50


async def test_a_busy_loop_is_woken_once_per_batch_not_per_sample(router, namespace):
    """While the loop is busy, samples wait in the subscription's inbox and one drain is
    scheduled: a flood cannot fill the loop's self-pipe (which then drops signal wake-ups, so
    SIGTERM is lost — seen at speed max under load). The Fifo bound holds and drops are counted."""
    async with router.bus(namespace) as a, router.bus(namespace) as b:
        key = a.keys.service("t", "flood")
        sub = b.subscribe(key, Click, Fifo(100))
        pub = a.publisher(key, Click)
        t_end = time.monotonic() + 5
        while sub.received == 0:  # matched
            assert time.monotonic() < t_end
            pub.put(Click(point_m=(0, 0, 0)))
            await asyncio.sleep(0.05)
        while sub.get_nowait() is not None:
            pass
        wakeups = 0
        real = b._hand_over

        def counting(fn, *args):
            nonlocal wakeups
            wakeups += 1
            real(fn, *args)

        b._hand_over = counting
        for i in range(2000):
            pub.put(Click(point_m=(float(i), 0, 0)))
        time.sleep(1.0)  # the loop is busy (blocked) while the 2,000 samples arrive
        await asyncio.sleep(0.1)
        while sub.received < 2000 - sub.dropped and time.monotonic() < t_end + 10:
            await asyncio.sleep(0.05)
        assert wakeups < 20, f"{wakeups} loop wake-ups for one burst"
        queued = []
        while (m := sub.get_nowait()) is not None:
            queued.append(m.point_m[0])
        assert len(queued) == 100 and queued[-1] == 1999.0, "the newest 100 kept, in order"
        assert sub.dropped >= 1800 and b.counters.dropped >= 1800, "the Fifo bound is real and its drops counted"


async def test_big_payloads_are_delivered_or_refused_with_a_reason(router, namespace):
    """issue 14: 5 MB puts back to back arrived 3 of 5 and 50 MB ones not at all, silently
    (congestion control DROP). Big puts now wait for the link (BLOCK); beyond the codec's 64 MB
    bound a put is refused with the reason."""
    import numpy as np

    from schemas.perception import PointCloud
    from services.common.bus import PayloadTooLarge

    async with router.bus(namespace) as a, router.bus(namespace) as b:
        key = a.keys.service("t", "big")
        sub = b.subscribe(key, PointCloud, Fifo(8))
        pub = a.publisher(key, PointCloud)
        probe = PointCloud(points_m=np.zeros((1, 3), np.float32))
        t_end = time.monotonic() + 5
        while sub.get_nowait() is None:  # matched
            assert time.monotonic() < t_end
            pub.put(probe)
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.2)
        while sub.get_nowait() is not None:
            pass
        big = PointCloud(points_m=np.ones((440_000, 3), np.float32))  # 5.3 MB
        pub.put(big)
        got = await sub.get(timeout=20)
        assert len(got.points_m) == 440_000
        assert a.counters.big_out >= 1
        # (5 back to back arrive 5 of 5 on an idle machine; one full run under load lost one even
        # with BLOCK: see docs/architecture.md, Reliability -- a delivery figure, not a test)
        with pytest.raises(PayloadTooLarge, match="exceeds the 67 MB bound"):
            a.publish_bytes(key, bytes(70 * 1024 * 1024))
        assert a.counters.refused_out == 1


async def test_query_admission_refuses_with_a_reason(router, namespace):
    """A queryable with bounds refuses, at once and with the reason, requests beyond its size
    bound or beyond its in-flight bound (never an unbounded queue of decoded requests)."""
    from schemas.common import Ack

    async with router.bus(namespace) as server, router.bus(namespace) as client:
        key = server.keys.service("t", "slow")
        release = asyncio.Event()

        async def slow(_req: Empty) -> Ack:
            await release.wait()
            return Ack(ok=True)

        server.serve(key, Empty, Ack, slow, max_in_flight=1, max_request_bytes=64)
        await asyncio.sleep(0.3)
        first = asyncio.ensure_future(client.query(key, Empty(), Ack, timeout=10))
        t_end = time.monotonic() + 5
        while not server._tasks and time.monotonic() < t_end:
            await asyncio.sleep(0.01)
        for _ in range(3):
            with pytest.raises(QueryError, match="busy: 1 requests"):
                await client.query(key, Empty(), Ack, timeout=5)
        release.set()
        assert (await first).ok
        with pytest.raises(QueryError, match="refused: the request is"):
            await client.query(key, Click(point_m=(0, 0, 0), source="test"), Ack, timeout=5)  # ~100 bytes
        assert server.counters.refused_queries >= 3


async def test_an_absurd_key_is_refused_before_zenoh(router, namespace):
    """A key no Zenoh batch can hold is refused by the bus (ValueError, a handler error where it
    happens) instead of reaching Zenoh, whose BLOCK put panics and poisons the session."""
    from schemas.common import Ack

    async with router.bus(namespace) as bus:
        long_key = bus.keys.service("t", "x" * 100_000)
        for call in (lambda: bus.publish(long_key, Empty()), lambda: bus.publisher(long_key, Empty),
                     lambda: bus.publish_bytes(long_key, b"x")):
            with pytest.raises(ValueError, match="key of"):
                call()
        with pytest.raises(ValueError, match="key of"):
            await bus.query(long_key, Empty(), Ack, timeout=1)
        bus.publish(bus.keys.service("t", "fine"), Empty())  # the session still works


async def test_a_link_lost_under_a_stalled_process_is_counted(router, namespace):
    """issue 14: "transport drops invisible". Zenoh's router closes a link whose queue a BLOCK put
    has waited on for 5 s (`block.wait_before_close`): a subscriber not scheduled that long (here
    SIGSTOP for 8 s while 20 kB BLOCK puts flood its key) loses everything in flight to it and gets
    a new link at once — silently, before. Its bus now counts the loss (the heartbeat's
    ``link_losses``) and logs it; the service lives on and answers again."""
    import os
    import signal

    import zenoh

    from schemas.common import Heartbeat
    from tests.harness import heartbeat

    async with router.bus(namespace) as bus, ServiceUnderTest(ECHO, router, namespace, name="echo") as svc:
        key = bus.keys.service("echo", "in")
        hb0 = await heartbeat(bus, "echo", timeout=5)
        assert hb0.link_losses == 0
        pub = bus.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        try:
            os.kill(svc.proc.pid, signal.SIGSTOP)
            try:
                def flood() -> None:  # blocks once the router's queue to the stopped echo is full
                    t_end = time.monotonic() + 8.0
                    while time.monotonic() < t_end:
                        pub.put(bytes(20_000))

                await asyncio.to_thread(flood)
            finally:
                os.kill(svc.proc.pid, signal.SIGCONT)
            hbs = bus.subscribe(bus.keys.heartbeat("echo"), Heartbeat, Latest())
            hb = await hbs.wait_for(lambda h: h.link_losses >= 1, 15)
            assert hb.pid == hb0.pid and svc.alive
        finally:
            pub.undeclare()
    assert "lost the link to" in svc.output, svc.output[-2000:]


def test_the_block_close_bound_is_a_setting(monkeypatch):
    """`BusOptions.block_close_s` ($ELLE_ZENOH_BLOCK_CLOSE_S): Zenoh's 5 s unless set."""
    from services.common.bus import BusOptions

    key = "transport/link/tx/queue/congestion_control/block/wait_before_close"
    monkeypatch.delenv("ELLE_ZENOH_BLOCK_CLOSE_S", raising=False)
    assert BusOptions().zenoh_config().get_json(key) == "5000000"
    monkeypatch.setenv("ELLE_ZENOH_BLOCK_CLOSE_S", "30")
    assert BusOptions().zenoh_config().get_json(key) == "30000000"
