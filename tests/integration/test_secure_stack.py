"""The secure stack on loopback (issue 14 item 6): `elle up` of a stack with ``[security]``, its
router on TLS with mutual authentication and the access control generated from the services'
declarations. The test's sessions take the identities of services that run "elsewhere"
(``security.remote``): each is a real, authenticated Zenoh client, so what the router lets
through is what a service of that identity would get.

"Nothing got through" is checked behind a marker: every denied burst is followed, on the same
session, by a message that identity may send; a session's messages reach the router in order,
so once the marker has arrived at the observer the burst before it has been decided.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time

import pytest

from schemas.common import Ack, Empty, Heartbeat, Pose2D
from schemas.hw import BaseCmdVel, EStop, EStopState
from schemas.sim import LaserPointerCmd, ResetRequest, Truth
from schemas.supervisor import ServiceRequest, StackStatus
from services.common.bus import Bus, Fifo, QueryError
from tests.harness import free_port
from tests.helpers.secure import REPO, SecureUp, identity_bus, make_credentials, write_secure_stack

N = 100
REMOTE = ["sim", "perception", "navigation", "interface"]


@pytest.fixture(scope="module")
def creds(tmp_path_factory):
    return make_credentials(tmp_path_factory.mktemp("secure"))


@pytest.fixture
def stack(tmp_path, creds, namespace):
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    path = write_secure_stack(tmp_path / "stack.toml", namespace=namespace, listen=[endpoint], creds=creds[0],
                              remote=REMOTE, services="""
        [services.executive]
        module = "services.common.placeholder"
        args = ["executive"]
    """)
    up = SecureUp(path, tmp_path / "up.log").start()
    up.wait_listening("127.0.0.1", port)
    yield up, endpoint
    up.stop()


class Collector:
    """Every message of a subscription, in order (a callback: nothing is consumed by waiting)."""

    def __init__(self, bus: Bus, key: str, model: type) -> None:
        self.items: list = []
        bus.subscribe(key, model, Fifo(4096), self.items.append)

    async def wait_for(self, pred, timeout_s: float = 5.0):
        t_end = asyncio.get_running_loop().time() + timeout_s
        while asyncio.get_running_loop().time() < t_end:
            hit = next((m for m in self.items if pred(m)), None)
            if hit is not None:
                return hit
            await asyncio.sleep(0.02)
        raise AssertionError(f"no such message within {timeout_s} s (got {len(self.items)})")


async def sync(sender: Bus, marker: str, estops: Collector) -> None:
    """``sender`` engages the estop with ``marker`` (every identity may); wait until it arrived."""
    sender.publish(sender.keys.estop, EStop(engaged=True, reason=marker))
    await estops.wait_for(lambda m: m.reason == marker)


async def test_each_identity_writes_only_its_own_keys(stack, creds, namespace):
    up, ep = stack
    good = creds[0]
    async with identity_bus(good, "operator", ep, namespace) as op, identity_bus(good, "sim", ep, namespace) as sim, \
            identity_bus(good, "perception", ep, namespace) as per, identity_bus(good, "navigation", ep, namespace) as nav:
        await up.wait_status(op, services=("executive",))
        k = sim.keys
        cmd = Collector(sim, k.base_cmd_vel, BaseCmdVel)
        estop = Collector(sim, k.estop, EStop)
        release = Collector(sim, k.hw("estop", "release"), EStop)
        pointer = Collector(sim, k.sim_laser_pointer, LaserPointerCmd)
        beats = Collector(op, k.heartbeat("*"), Heartbeat)
        # the observer's subscriptions are in place once navigation's commands arrive (its key)
        for _ in range(100):
            nav.publish(k.base_cmd_vel, BaseCmdVel(linear_mps=0.0, lease_id="nav-hello"))
            if cmd.items:
                break
            await asyncio.sleep(0.05)
        assert cmd.items and cmd.items[0].lease_id == "nav-hello", "navigation's cmd_vel never reached the sim"
        await beats.wait_for(lambda b: b.service == "executive")  # the real one gets through

        for i in range(N):  # perception: not the base's owner, whatever key expression it tries
            per.publish(k.base_cmd_vel, BaseCmdVel(linear_mps=0.3, lease_id=f"per{i}"))
            per.publish(k.hw("base", "*"), BaseCmdVel(linear_mps=0.3, lease_id=f"perwild{i}"))
            per.publish(k.hw("**"), BaseCmdVel(linear_mps=0.3, lease_id=f"perwild2-{i}"))
            per.publish(k.heartbeat("interface"), Heartbeat(service="interface", pid=4242))
            per.publish(k.heartbeat("executive"), Heartbeat(service="executive", pid=4242))
            per.publish(k.hw("estop", "release"), EStop(engaged=False, reason=f"per-release{i}"))
            per.publish(k.sim_laser_pointer, LaserPointerCmd(on=True, target_world_m=(1.0, 0.0, 0.7)))
        per.declare_token(k.live("interface"))
        per.declare_token(k.live("supervisor-spoof"))
        await sync(per, "per-sync", estop)  # perception may engage the estop: that one got through
        nav.publish(k.base_cmd_vel, BaseCmdVel(linear_mps=0.0, lease_id="nav-bye"))
        await cmd.wait_for(lambda m: m.lease_id == "nav-bye")
        await sync(op, "op-sync", estop)

        assert [m.lease_id for m in cmd.items if m.lease_id.startswith("per")] == []
        assert {m.lease_id for m in cmd.items} == {"nav-hello", "nav-bye"}
        assert release.items == [] and pointer.items == []
        assert [b for b in beats.items if b.pid == 4242] == [], "a spoofed heartbeat reached the operator"
        assert await op.alive(k.live("executive"), timeout=2.0), "the real executive's token is visible"
        alive = await op.alive(k.live("*"), timeout=2.0)
        assert not any(a.endswith("/live/interface") or a.endswith("supervisor-spoof") for a in alive), alive
        st = await op.query(k.supervisor("status"), Empty(), StackStatus, timeout=3)
        assert {s.name: s.state for s in st.services} == {"executive": "running"}

        # the operator: the estop release and the laser pointer are its
        op.publish(k.hw("estop", "release"), EStop(engaged=False, reason="operator-release"))
        op.publish(k.sim_laser_pointer, LaserPointerCmd(on=False))
        await release.wait_for(lambda m: m.reason == "operator-release")
        await pointer.wait_for(lambda m: m.on is False)
        assert len(release.items) == 1 and len(pointer.items) == 1


async def _denied_queries(bus: Bus, calls: int) -> int:
    """How many of ``calls`` control queries got an answer (each waits 2 s, all at once)."""
    k = bus.keys

    async def one(i: int) -> int:
        key, req, rep = [(k.supervisor("status"), Empty(), StackStatus),
                         (k.supervisor("restart"), ServiceRequest(service="executive"), Ack),
                         (k.supervisor("down"), Empty(), Ack),
                         (k.sim_reset, ResetRequest(scenario="empty_chair"), Ack),
                         (f"{k.ns}/**", Empty(), Ack)][i % 5]
        try:
            await bus.query(key, req, rep, timeout=2.0)
            return 1
        except QueryError:
            return 0

    return sum(await asyncio.gather(*(one(i) for i in range(calls))))


async def test_control_queries_only_from_the_operator(stack, creds, namespace):
    up, ep = stack
    good, wrong = creds
    resets: list[ResetRequest] = []

    async def on_reset(req: ResetRequest) -> Ack:
        resets.append(req)
        return Ack(ok=True, reason="reset")

    async with identity_bus(good, "operator", ep, namespace) as op, identity_bus(good, "sim", ep, namespace) as sim:
        st = await up.wait_status(op, services=("executive",))
        pid = st.services[0].pid
        sim.serve(sim.keys.sim_reset, ResetRequest, Ack, on_reset)
        for who in ("perception", "navigation", "stranger"):  # stranger: the right CA, an identity nobody knows
            async with identity_bus(good, who, ep, namespace) as intruder:
                assert await _denied_queries(intruder, N) == 0, who
        # a revoked operator console's certificate (a copy: right CA, still valid) gets nothing either
        async with identity_bus(good.parent / "stolen", "operator-lost", ep, namespace) as thief:
            assert await _denied_queries(thief, N) == 0, "operator-lost (revoked)"
        assert resets == []
        st = await op.query(op.keys.supervisor("status"), Empty(), StackStatus, timeout=3)
        assert [(s.name, s.pid, s.restarts) for s in st.services] == [("executive", pid, 0)], "the stack is untouched"

        # no certificate, or one of another CA (even for "operator"): no session at all
        for creds_dir, who in ((None, "operator"), (wrong, "operator")):
            with pytest.raises(Exception):
                await identity_bus(creds_dir, who, ep, namespace, timeout_s=1.5).open()
        with pytest.raises(Exception):  # nor plain TCP on the TLS port
            await identity_bus(None, "operator", ep.replace("tls/", "tcp/"), namespace, timeout_s=1.5).open()

        # another operator console has the operator's rights
        async with identity_bus(good, "operator-tablet", ep, namespace) as tablet:
            st = await tablet.query(tablet.keys.supervisor("status"), Empty(), StackStatus, timeout=3)
            assert [s.name for s in st.services] == ["executive"]
        # the operator may: reset the sim, restart a service, stop the stack
        ack = await op.query(op.keys.sim_reset, ResetRequest(scenario="empty_chair"), Ack, timeout=5)
        assert ack.ok and [r.scenario for r in resets] == ["empty_chair"]
        ack = await op.query(op.keys.supervisor("restart"), ServiceRequest(service="executive"), Ack, timeout=30)
        assert ack.ok, ack.reason
        st = await up.wait_status(op, services=("executive",))
        assert st.services[0].pid != pid and st.services[0].restarts == 1
        ack = await op.query(op.keys.supervisor("down"), Empty(), Ack, timeout=5)
        assert ack.ok
    assert up.proc is not None
    up.proc.wait(30)
    assert up.proc.returncode == 0, up.output()[-2000:]


async def test_truth_reaches_the_eval_only(stack, creds, namespace):
    up, ep = stack
    good = creds[0]
    async with identity_bus(good, "operator", ep, namespace) as op, identity_bus(good, "sim", ep, namespace) as sim, \
            identity_bus(good, "eval", ep, namespace) as ev, identity_bus(good, "perception", ep, namespace) as per:
        await up.wait_status(op)
        k = sim.keys
        subs = {"operator": Collector(op, k.sim_truth(), Truth),
                "operator-all": Collector(op, f"{k.ns}/**", Truth),
                "perception": Collector(per, k.sim_truth("state"), Truth)}
        ev_truth = Collector(ev, k.sim_truth(), Truth)
        markers = {"operator": Collector(op, k.estop_state, EStopState),
                   "perception": Collector(per, k.estop_state, EStopState)}
        for _ in range(200):  # until the eval's subscription is in place
            sim.publish(k.sim_truth("state"), Truth(robot=Pose2D(), scenario="hello"))
            if ev_truth.items:
                break
            await asyncio.sleep(0.05)
        assert ev_truth.items, "the eval never got the truth"
        for i in range(N):
            sim.publish(k.sim_truth("state"), Truth(robot=Pose2D(x_m=float(i)), scenario=f"t{i}"))
        sim.publish(k.estop_state, EStopState(engaged=False, reason="truth-sync"))
        await ev_truth.wait_for(lambda t: t.scenario == f"t{N - 1}")
        assert len([t for t in ev_truth.items if t.scenario.startswith("t")]) == N
        for m in markers.values():
            await m.wait_for(lambda s: s.reason == "truth-sync")
        assert {n: len(s.items) for n, s in subs.items()} == {n: 0 for n in subs}
        assert op.counters.decode_errors > 0, "the operator's `**` subscription received other keys all along"


def _up(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("ELLE_SECURE_DIR", "ELLE_IDENTITY")}
    return subprocess.run([sys.executable, "-m", "services.cli", "up", *args, "--no-colour"], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, env=dict(env, PYTHONPATH=str(REPO)), stdin=subprocess.DEVNULL)


def test_listening_beyond_loopback_needs_the_secure_stack_or_a_loud_flag(tmp_path, namespace):
    port = free_port()
    r = _up("compose/placeholders.toml", "--listen", f"tcp/0.0.0.0:{port}")
    assert r.returncode == 2 and "beyond loopback" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = _up("compose/placeholders.toml", "--secure-dir", str(tmp_path / "empty"), "--listen", f"tls/127.0.0.1:{port}")
    assert r.returncode == 2 and "elle secure init" in r.stderr and "Traceback" not in r.stderr, r.stderr
    stack = tmp_path / "one.toml"
    stack.write_text(f'name = "one"\nnamespace = "{namespace}"\n[zenoh]\nlisten = ["tcp/0.0.0.0:{port}"]\n'
                     '[services.executive]\nmodule = "services.common.placeholder"\nargs = ["executive"]\n')
    up = SecureUp(stack, tmp_path / "up.log", args=("--insecure-listen",)).start()
    try:
        up.wait_listening("127.0.0.1", port)
        t_end = time.monotonic() + 20
        while "INSECURE" not in up.output() and time.monotonic() < t_end:
            time.sleep(0.1)
        assert "INSECURE: the router listens on tcp/0.0.0.0" in up.output(), up.output()[-2000:]
    finally:
        assert up.stop() == 0, up.output()[-2000:]
