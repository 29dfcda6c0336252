"""Composable actions over a real loopback bus (issue 8): cancelling a parent cancels its child
and waits for the child's clean-up; preemption waits for the old goal's clean-up; a goal's result
is never lost (fetched when the publication is missing); a client leaks nothing; goal deadlines
run on robot time."""

from __future__ import annotations

import asyncio
import time

from schemas.action import ActionStatus
from schemas.sim import Clock
from services.common.actions import ActionClient
from services.common.bus import Fifo
from services.common.clock import Clock as RobotClock
from tests.harness import ServiceUnderTest
from tests.helpers.echo_service import CleanupDone, CountGoal, RelayGoal, count_spec, relay_spec

ECHO = "tests.helpers.echo_service"


def echo(router, namespace, name: str, **config):
    return ServiceUnderTest(ECHO, router, namespace, name=name, config={"service_name": name, **config})


async def test_cancelling_a_parent_cancels_its_child_and_waits_for_its_clean_up(router, namespace):
    async with router.bus(namespace) as bus, echo(router, namespace, "echo_b"), \
            echo(router, namespace, "echo_a", child_service="echo_b"):
        cleanups = bus.subscribe(bus.keys.service("echo_b", "cleanup"), CleanupDone, Fifo(8))
        parent = ActionClient(bus, relay_spec("echo_a"))
        child_status = bus.subscribe(count_spec("echo_b").key(bus.keys, "status"), ActionStatus, Fifo(64))
        handle = await parent.send(RelayGoal(count=CountGoal(n=100_000, step_s=0.02, cleanup_s=0.3)), timeout_s=60)
        await asyncio.wait_for(handle.feedback.get(), 10)
        # wait until the child runs
        st = await child_status.wait_for(lambda s: s.state == "executing", 10)
        await handle.cancel()
        res = await asyncio.wait_for(handle.result(), 15)
        assert res.state == "canceled", res
        # the child was cancelled and had finished its 0.3 s clean-up before the parent ended
        done = cleanups.get_nowait()
        assert done is not None and done.goal_id == st.goal_id, "the child's clean-up ran before the parent's result"
        ended = await child_status.wait_for(lambda s: s.goal_id == st.goal_id and s.state in ("canceled", "succeeded", "failed"), 5)
        assert ended.state == "canceled"
        await parent.close()


async def test_preemption_waits_for_the_old_goals_clean_up(router, namespace):
    async with router.bus(namespace) as bus, echo(router, namespace, "echo"):
        client = ActionClient(bus, count_spec("echo", "count_preempt"))
        order: list[str] = []
        bus.subscribe(bus.keys.service("echo", "cleanup"), CleanupDone, Fifo(8), lambda m: order.append("cleanup"))
        old = await client.send(CountGoal(n=100_000, step_s=0.02, cleanup_s=0.5), timeout_s=60)
        await asyncio.wait_for(old.feedback.get(), 10)
        new = await client.send(CountGoal(n=3, step_s=0.01), timeout_s=30)
        order.append("new accepted")
        assert not new.done() or (await new.result()).state != "rejected"
        res_old = await asyncio.wait_for(old.result(), 10)
        assert res_old.state == "canceled"
        res_new = await asyncio.wait_for(new.result(), 10)
        assert res_new.state == "succeeded"
        assert order[:2] == ["cleanup", "new accepted"], f"the new goal started before the old one cleaned up: {order}"
        await client.close()


async def test_a_lost_result_publication_is_fetched(router, namespace):
    async with router.bus(namespace) as bus, echo(router, namespace, "echo", publish_results=False):
        client = ActionClient(bus, count_spec("echo"))
        t0 = time.monotonic()
        res = await asyncio.wait_for(client.run(CountGoal(n=3, step_s=0.01), timeout_s=30), 15)
        assert res.state == "succeeded" and res.result.total == 3
        assert time.monotonic() - t0 < 10, "fetched soon after the goal ended, not at its timeout"
        failed = await asyncio.wait_for(client.run(CountGoal(n=5, fail_at=1), timeout_s=30), 15)
        assert failed.state == "failed" and "fail at 1" in failed.reason
        await client.close()


async def test_a_client_leaks_no_subscription_nor_task(router, namespace):
    async with router.bus(namespace) as bus, echo(router, namespace, "echo"):
        before = bus.resources()
        client = ActionClient(bus, count_spec("echo"))
        for _ in range(3):
            assert (await client.run(CountGoal(n=2, step_s=0.01), timeout_s=30)).state == "succeeded"
        busy = await client.send(CountGoal(n=100_000, step_s=0.02), timeout_s=60)
        rejected = await client.send(CountGoal(n=1), timeout_s=30)
        assert (await rejected.result()).state == "rejected"
        async with client.goal(CountGoal(n=100_000, step_s=0.02), timeout_s=60) as h:
            pass  # cancelled on the way out (and rejected anyway: busy)
        await busy.cancel(wait_s=10)
        assert busy.done() and h.done()
        assert client.resources() == {"handles": 0, "subscriptions": 1, "tasks": 0}, client.resources()
        await client.close()
        await asyncio.sleep(0)  # let finished tasks leave the bus's set
        assert bus.resources() == before, (bus.resources(), before)


async def test_goal_deadlines_are_robot_time(router, namespace):
    async with router.bus(namespace) as bus, echo(router, namespace, "echo"):
        pub = bus.publisher(bus.keys.sim_clock, Clock)
        bus.clock = RobotClock(bus)
        t = 1000.0
        while not bus.clock.following_sim:  # until the service and we follow the fake sim
            pub.put(Clock(sim_time_s=t))
            await asyncio.sleep(0.02)
        client = ActionClient(bus, count_spec("echo"))
        handle = await client.send(CountGoal(n=1000, step_s=1.0), timeout_s=20.0)  # 1000 robot s of work
        await asyncio.wait_for(handle.feedback.get(), 10)
        t0 = time.monotonic()
        while not handle.done():  # the sim runs 50x faster than the wall
            t += 1.0
            pub.put(Clock(sim_time_s=t, real_time_factor=50))
            await asyncio.sleep(0.02)
            assert time.monotonic() - t0 < 15
        res = await handle.result()
        assert res.state == "timed_out" and "robot time" in res.reason, res
        assert time.monotonic() - t0 < 5, "20 s of robot time at 50x is under a second of wall time"
        await client.close()


async def test_a_goal_whose_sender_is_cancelled_while_it_is_being_accepted_does_not_run_on(router, namespace):
    """A stop pressed just after a goal was sent (the sender cancelled while the server decides):
    the goal must not go on running with nobody to stop it — the client cancels it by its id, and
    a cancel that overtakes its goal request makes the server refuse the goal."""
    async with router.bus(namespace) as bus, echo(router, namespace, "echo_c"):
        client = ActionClient(bus, count_spec("echo_c"))
        status = bus.subscribe(count_spec("echo_c").key(bus.keys, "status"), ActionStatus, Fifo(256))
        for delay_s in (0.0, 0.001, 0.003, 0.01):
            send = asyncio.ensure_future(client.send(CountGoal(n=100_000, step_s=0.02), timeout_s=60))
            await asyncio.sleep(delay_s)
            if send.done():  # accepted already: an ordinary cancel
                await send.result().cancel()
            else:
                send.cancel()
                try:
                    await send
                except asyncio.CancelledError:
                    pass
        # within a few seconds, no goal of these is still running on the server
        t_end = time.monotonic() + 5.0
        running: set[str] = set()
        ended: set[str] = set()
        while time.monotonic() < t_end:
            while (st := status.get_nowait()) is not None:
                if st.state in ("accepted", "executing") and st.goal_id not in ended:
                    running.add(st.goal_id)
                elif st.state in ("succeeded", "canceled", "failed", "rejected", "timed_out"):
                    running.discard(st.goal_id)
                    ended.add(st.goal_id)
            await asyncio.sleep(0.05)
        assert not running, f"goals left running on the server after their sender was cancelled: {running}"
        await client.close()


async def test_a_goal_cancelled_before_its_handler_starts_still_ends_canceled(router, namespace):
    """A cancel that lands between a goal's acceptance and its handler's first step (the task is
    cancelled before it ever runs): the server must still publish the goal's terminal state and
    keep its result — else the goal stays "accepted" for ever and its client waits out the timeout."""
    from schemas.action import CancelRequest

    from services.common.actions import ActionServer

    async def never(goal, ctx):  # pragma: no cover - cancelled before it runs
        raise AssertionError("the handler must not run")

    async with router.bus(namespace) as bus:
        spec = count_spec("inproc")
        server = ActionServer(bus, spec, never)
        status = bus.subscribe(spec.key(bus.keys, "status"), ActionStatus, Fifo(16))
        resp = await server._on_goal(server.GoalReq(goal_id="g0", timeout_s=10, goal=CountGoal(n=1)))
        assert resp.accepted
        task = server.running["g0"]
        cancel = await server._on_cancel(CancelRequest(goal_id="g0"))  # no await point in between: not started yet
        assert cancel.accepted
        await asyncio.gather(task, return_exceptions=True)
        assert server.results["g0"].state == "canceled"
        ended = await status.wait_for(lambda s: s.goal_id == "g0" and s.state == "canceled", 5)
        assert ended.reason
        await server.close()


async def test_a_sender_cancelled_before_the_servers_answer_waits_for_the_goals_clean_up(router, namespace):
    """The race of CI at 85aa0c0: the server accepted and started a goal, and the sender was
    cancelled before the acceptance reached it (a parent cancelled just after it started a child).
    The sender's cancellation must go on only after the goal's clean-up, as for a goal it knew was
    running — else the parent ends while its child still moves. The answer is held back here so the
    cancellation lands in that window every time."""
    async with router.bus(namespace) as bus, echo(router, namespace, "echo_d"):
        cleanups = bus.subscribe(bus.keys.service("echo_d", "cleanup"), CleanupDone, Fifo(8))
        status = bus.subscribe(count_spec("echo_d").key(bus.keys, "status"), ActionStatus, Fifo(64))
        answered = asyncio.Event()
        real_query = bus.query

        async def held_back_query(key, request, model, timeout=5.0):
            reply = await real_query(key, request, model, timeout=timeout)
            if key.endswith("/goal"):
                answered.set()
                await asyncio.Event().wait()  # the answer never reaches the sender: it is cancelled first
            return reply

        bus.query = held_back_query
        client = ActionClient(bus, count_spec("echo_d"))
        send = asyncio.ensure_future(client.send(CountGoal(n=100_000, step_s=0.02, cleanup_s=0.3), timeout_s=60))
        await asyncio.wait_for(answered.wait(), 10)
        started = await status.wait_for(lambda s: s.state == "executing", 10)
        send.cancel()
        try:
            await asyncio.wait_for(send, 15)
        except asyncio.CancelledError:
            pass
        done = cleanups.get_nowait()
        assert done is not None and done.goal_id == started.goal_id, \
            "the sender's cancellation went on before the goal's clean-up"
        ended = await status.wait_for(lambda s: s.goal_id == started.goal_id and s.state in ("canceled", "succeeded", "failed"), 5)
        assert ended.state == "canceled"
        await client.close()


async def test_a_service_stopping_ends_its_running_goals_canceled_and_says_so(router, namespace):
    """A service stopped while one of its goals runs (the echo has no teardown of its own): the
    runtime cancels the goal, lets its clean-up run and publishes its result before the session
    closes — the client hears "canceled", not the liveliness loss, and nothing is raised."""
    async with router.bus(namespace) as bus:
        cleanups = bus.subscribe(bus.keys.service("echo_e", "cleanup"), CleanupDone, Fifo(8))
        async with echo(router, namespace, "echo_e") as svc:
            client = ActionClient(bus, count_spec("echo_e"))
            handle = await client.send(CountGoal(n=100_000, step_s=0.02, cleanup_s=0.2), timeout_s=60)
            await asyncio.wait_for(handle.feedback.get(), 10)
        res = await asyncio.wait_for(handle.result(), 15)
        assert res.state == "canceled", res
        assert (await cleanups.get(timeout=5)).goal_id == handle.goal_id
        assert "Task exception was never retrieved" not in svc.output and "Traceback" not in svc.output, svc.output[-2000:]
        await client.close()
